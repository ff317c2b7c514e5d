#include "lod.hpp"

#include <array>
#include <string>

#include "canonical.hpp"

namespace armesh {

namespace {

std::vector<Vec3> positions_after(const SplitView& sp, int64_t n) {
    std::vector<Vec3> p(static_cast<size_t>(n + 1));
    p[0] = sp.root;
    for (int64_t i = 0; i < n; ++i) {
        const double* d = sp.offset + 3 * i;
        const auto [kept, moved] = split_positions(p[sp.vsid[i]], {d[0], d[1], d[2]},
                                                   sp.midpoint[i] != 0);
        p[sp.vsid[i]] = kept;
        p[i + 1] = moved;
    }
    return p;
}

// ancestor[u]: the vertex that u is part of after n splits (u itself for u <= n); a
// vertex's parent (the vertex its split split) is born before it, so one ascending pass.
std::vector<int32_t> ancestors(const SplitView& sp, int64_t n) {
    std::vector<int32_t> ancestor(static_cast<size_t>(sp.n_splits + 1));
    for (int64_t u = 0; u <= sp.n_splits; ++u)
        ancestor[u] = static_cast<int32_t>(u <= n ? u : ancestor[sp.vsid[u - 1]]);
    return ancestor;
}

// The rows' images that keep W distinct vertices (the others are faces of rows kept).
template <size_t W>
std::vector<std::array<int32_t, W>> image(const int64_t* rows, int64_t n_rows,
                                          const std::vector<int32_t>& ancestor) {
    const int64_t n_full = static_cast<int64_t>(ancestor.size());
    std::vector<std::array<int32_t, W>> out;
    out.reserve(static_cast<size_t>(n_rows));
    for (int64_t i = 0; i < n_rows; ++i) {
        std::array<int32_t, W> r;
        for (size_t k = 0; k < W; ++k) {
            const int64_t v = rows[W * i + k];
            if (v < 0 || v >= n_full)
                fail("full complex row " + std::to_string(i) + " names vertex " +
                     std::to_string(v) + " but the PSC has " + std::to_string(n_full));
            r[k] = ancestor[v];
        }
        bool distinct = r[0] != r[1];
        if constexpr (W == 3) distinct = distinct && r[1] != r[2] && r[0] != r[2];
        if (distinct) out.push_back(r);
    }
    return out;
}

}  // namespace

LevelOfDetail lod_from_full(const SplitView& sp, int64_t n, const int64_t* full_edges,
                            int64_t n_edges, const int64_t* full_triangles, int64_t n_triangles) {
    require(0 <= n && n <= sp.n_splits, "n_splits out of range");
    for (int64_t i = 0; i < sp.n_splits; ++i)
        if (sp.vsid[i] < 0 || sp.vsid[i] > i)
            fail("split " + std::to_string(i) + ": vsid " + std::to_string(sp.vsid[i]) +
                 " out of range (the complex has " + std::to_string(i + 1) + " vertices)");
    const std::vector<int32_t> ancestor = ancestors(sp, n);
    LevelOfDetail out;
    out.vertices = positions_after(sp, n);
    out.edges = canonical(image<2>(full_edges, n_edges, ancestor), n + 1);
    out.triangles = canonical(image<3>(full_triangles, n_triangles, ancestor), n + 1);
    return out;
}

}  // namespace armesh
