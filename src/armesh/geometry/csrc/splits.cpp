#include "splits.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace armesh {

void check_split_view(const SplitView& sp) {
    for (double x : sp.root) require(std::isfinite(x), "root must be 3 finite numbers");
    if (sp.topo_offsets[0] != 0) fail("topo_offsets must start at 0");
    for (int64_t i = 0; i < sp.n_splits; ++i) {
        // a split with no labels is let through: the replay words it as psc.Replay does
        // ("topo has 0 labels but the star has ...")
        if (sp.topo_offsets[i + 1] < sp.topo_offsets[i])
            fail("split " + std::to_string(i) + ": topo_offsets decrease");
        for (int k = 0; k < 3; ++k)
            if (!std::isfinite(sp.offset[3 * i + k]))
                fail("split " + std::to_string(i) + ": offset is not finite");
    }
}

void replay_splits(const SplitView& sp, int64_t n, Replay& state, bool check,
                   const std::function<void(int64_t, const Star&)>& after) {
    // the final sizes, from the labels alone (what each split adds), so the state's
    // arrays are allocated once
    int64_t n_edges = static_cast<int64_t>(state.edges().size());
    int64_t n_triangles = static_cast<int64_t>(state.triangles().size());
    for (int64_t i = 0; i < n; ++i) {
        const int64_t end = sp.topo_offsets[i + 1];
        if (end == sp.topo_offsets[i]) continue;  // no labels: the replay stops there
        n_edges += sp.topo[sp.topo_offsets[i]] == V1;
        for (int64_t j = sp.topo_offsets[i] + 1; j < end; ++j) {
            const uint8_t lab = sp.topo[j];
            n_edges += lab == E2 || lab == E3;
            n_triangles += lab == E3 || lab == F2;
        }
    }
    state.reserve(state.n_vertices() + n, n_edges, n_triangles);
    Star star;
    for (int64_t i = 0; i < n; ++i) {
        const int64_t s = sp.vsid[i], t = state.n_vertices();
        if (s < 0 || s >= t)
            fail("split " + std::to_string(i) + ": vsid " + std::to_string(s) +
                 " out of range (the complex has " + std::to_string(t) + " vertices)");
        // look-ahead: each later split's misses are started a step of the chain at a time
        if (i + 3 < n) state.prefetch_slots(sp.vsid[i + 3]);
        if (i + 2 < n) state.prefetch_lists(sp.vsid[i + 2]);
        if (i + 1 < n) state.prefetch_star(sp.vsid[i + 1]);
        state.star(s, star);
        const uint8_t* topo = sp.topo + sp.topo_offsets[i];
        const size_t n_topo = static_cast<size_t>(sp.topo_offsets[i + 1] - sp.topo_offsets[i]);
        if ((check || n_topo != star.size()) && !labels_fit(topo, n_topo, star))
            fail("split " + std::to_string(i) + ": split of vertex " + std::to_string(s) + ": " +
                 check_labels(topo, n_topo, star));
        const double* d = sp.offset + 3 * i;
        state.apply(s, sp.midpoint[i] != 0, {d[0], d[1], d[2]}, topo, star);
        if (after) after(i, star);
    }
}

}  // namespace armesh
