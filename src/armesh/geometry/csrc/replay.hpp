// A progressive simplicial complex being refined split by split, with libpsc's simplex
// numbering (geometry/psc.py's Replay, which documents the rules).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "arrays.hpp"
#include "id_lists.hpp"

namespace armesh {

enum Label : uint8_t { V0 = 0, V1, E0, E1, E2, E3, F0, F1, F2 };

// The star of a vertex: its edge and triangle ids ascending, the far vertex of each
// edge and the far pair of each triangle (in the triangle's stored order), and where
// each of that pair is among the edges' far vertices (its first position; -1: none).
// Ids are int32 here and in the Replay (IdLists' limit): half the memory traffic of a
// replay, which is bound by cache misses on these arrays.
struct Star {
    std::vector<int32_t> edge_ids, triangle_ids, edge_others;
    std::vector<std::array<int32_t, 2>> triangle_others;
    std::vector<std::array<int32_t, 2>> triangle_edges;
    size_t size() const { return 1 + edge_ids.size() + triangle_ids.size(); }
};

// Whether `topo` fits `star` (the rules of psc.check_labels), fast; and why not (empty
// when it fits), worded as psc.check_labels words it.
bool labels_fit(const uint8_t* topo, size_t n_topo, const Star& star);
std::string check_labels(const uint8_t* topo, size_t n_topo, const Star& star);

// Where a split puts its two vertices: the new one at p + d, the split one at p - d
// (midpoint split) or where it was. Replay::apply and lod_from_full both call this, so
// their positions round alike (they are compared bit for bit).
inline std::array<Vec3, 2> split_positions(const Vec3& p, const Vec3& d, bool midpoint) {
    const Vec3 moved{p[0] + d[0], p[1] + d[1], p[2] + d[2]};
    const Vec3 kept = midpoint ? Vec3{p[0] - d[0], p[1] - d[1], p[2] - d[2]} : p;
    return {kept, moved};
}

class Replay {
public:
    explicit Replay(const Vec3& root);

    int64_t n_vertices() const { return static_cast<int64_t>(positions_.size()); }
    // Room for a complex of these sizes (a hint): growing the arrays by doubling copied
    // them and touched fresh pages again at every step.
    void reserve(int64_t n_vertices, int64_t n_edges, int64_t n_triangles);
    void star(int64_t v, Star& out) const;
    // Hints, in the order a look-ahead issues them for one vertex (several splits ahead,
    // then nearer): where its lists are, its lists, the simplices they name. A vertex
    // that does not exist yet is skipped; nothing changes.
    void prefetch_slots(int64_t v) const;
    void prefetch_lists(int64_t v) const;
    void prefetch_star(int64_t v) const;
    // Split vertex `s` (its star already in `star`); labels are trusted here.
    void apply(int64_t s, bool midpoint, const Vec3& offset, const uint8_t* topo, const Star& star);

    const std::vector<Vec3>& positions() const { return positions_; }
    const std::vector<std::array<int32_t, 2>>& edges() const { return edges_; }
    const std::vector<std::array<int32_t, 3>>& triangles() const { return triangles_; }
    // Canonical rows (each sorted, rows in lexicographic order, no repeats) of the
    // current complex, flat: 2 (3) ids per row.
    std::vector<int64_t> canonical_edges() const;
    std::vector<int64_t> canonical_triangles() const;

private:
    void add_edge(int32_t u, int32_t v);
    void add_triangle(int32_t u, int32_t v, int32_t w);

    std::vector<Vec3> positions_;
    std::vector<std::array<int32_t, 2>> edges_;
    std::vector<std::array<int32_t, 3>> triangles_;
    IdLists edges_of_, triangles_of_;  // per vertex: its edge (triangle) ids, ascending
    // per vertex: its position among the far vertices of the star being read; -1 outside
    // star() (an index there, so finding a triangle's edges costs no search)
    mutable std::vector<int32_t> star_slot_;
};

}  // namespace armesh
