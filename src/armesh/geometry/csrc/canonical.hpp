// Rows of vertex ids in the form SimplicialComplex stores them: each row sorted, rows in
// lexicographic order, no repeats.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <vector>

namespace armesh {

template <size_t W>
inline void sort_row(std::array<int32_t, W>& r) {
    if (r[0] > r[1]) std::swap(r[0], r[1]);
    if constexpr (W == 3) {
        if (r[1] > r[2]) std::swap(r[1], r[2]);
        if (r[0] > r[1]) std::swap(r[0], r[1]);
    }
}

// Rows sorted within, then in lexicographic order, repeats dropped, flat: a counting
// sort by the first vertex, then a sort of each (short) bucket.
template <size_t W>
std::vector<int64_t> canonical(const std::vector<std::array<int32_t, W>>& rows,
                               int64_t n_vertices) {
    std::vector<int64_t> start(n_vertices + 1, 0);
    for (auto r : rows) {
        sort_row(r);
        ++start[r[0] + 1];
    }
    for (int64_t v = 0; v < n_vertices; ++v) start[v + 1] += start[v];
    std::vector<std::array<int32_t, W>> sorted(rows.size());
    std::vector<int64_t> fill(start.begin(), start.end() - 1);
    for (auto r : rows) {
        sort_row(r);
        sorted[fill[r[0]]++] = r;
    }
    for (int64_t v = 0; v < n_vertices; ++v)
        if (start[v + 1] - start[v] > 1)
            std::sort(sorted.begin() + start[v], sorted.begin() + start[v + 1]);
    std::vector<int64_t> flat;
    flat.reserve(W * sorted.size());
    for (size_t i = 0; i < sorted.size(); ++i)
        if (i == 0 || sorted[i] != sorted[i - 1]) flat.insert(flat.end(), sorted[i].begin(), sorted[i].end());
    return flat;
}

}  // namespace armesh
