// The viewer's timeline (eval/viewer.py: timeline): every edge and triangle occurrence
// with the level it is born and dies at, and every position change, in one replay.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "splits.hpp"

namespace armesh {

template <size_t W>
struct Occurrences {
    std::vector<std::array<int64_t, W>> vertices;  // as the replay stores the simplex
    std::vector<int64_t> birth, death;             // death -1: alive at the end
    std::vector<int64_t> current;                  // simplex id -> its latest occurrence

    void born(int64_t id, const std::array<int32_t, W>& v, int64_t level) {
        if (static_cast<size_t>(id) >= current.size()) current.resize(id + 1, -1);
        current[id] = static_cast<int64_t>(vertices.size());
        std::array<int64_t, W> wide;
        for (size_t k = 0; k < W; ++k) wide[k] = v[k];
        vertices.push_back(wide);
        birth.push_back(level);
        death.push_back(-1);
    }
    void died(int64_t id, int64_t level) { death[current[id]] = level; }
};

struct Timeline {
    Occurrences<2> edges;
    Occurrences<3> triangles;
    std::vector<int64_t> move_level, move_vertex;
    std::vector<double> move_position;  // 3 per move
    std::vector<int64_t> n_edges, n_triangles;  // per level
};

// Throws invalid_argument "split i: ..." for a record that does not replay.
Timeline make_timeline(const SplitView& splits);

}  // namespace armesh
