#include "timeline.hpp"

namespace armesh {

Timeline make_timeline(const SplitView& sp) {
    Timeline tl;
    Replay state(sp.root);
    auto move = [&](int64_t level, int64_t v, const Vec3& p) {
        tl.move_level.push_back(level);
        tl.move_vertex.push_back(v);
        tl.move_position.insert(tl.move_position.end(), p.begin(), p.end());
    };
    move(0, 0, sp.root);
    tl.n_edges.push_back(0);
    tl.n_triangles.push_back(0);
    size_t n_edges = 0, n_triangles = 0;
    Vec3 old_position = sp.root;  // of the vertex the next split splits, before it
    // the same order as viewer._record: moved edges (E1, in star order), new edges, then
    // the same for triangles, then the new vertex's position and the split one's
    replay_splits(sp, sp.n_splits, state, true, [&](int64_t i, const Star& star) {
        const int64_t level = i + 1, s = sp.vsid[i];
        const uint8_t* topo = sp.topo + sp.topo_offsets[i];
        const size_t n_e = star.edge_ids.size();
        for (size_t k = 0; k < n_e; ++k)
            if (topo[1 + k] == E1) {
                tl.edges.died(star.edge_ids[k], level);
                tl.edges.born(star.edge_ids[k], state.edges()[star.edge_ids[k]], level);
            }
        for (size_t e = n_edges; e < state.edges().size(); ++e)
            tl.edges.born(static_cast<int64_t>(e), state.edges()[e], level);
        for (size_t k = 0; k < star.triangle_ids.size(); ++k)
            if (topo[1 + n_e + k] == F1) {
                const int64_t f = star.triangle_ids[k];
                tl.triangles.died(f, level);
                tl.triangles.born(f, state.triangles()[f], level);
            }
        for (size_t f = n_triangles; f < state.triangles().size(); ++f)
            tl.triangles.born(static_cast<int64_t>(f), state.triangles()[f], level);
        move(level, level, state.positions()[level]);
        if (state.positions()[s] != old_position) move(level, s, state.positions()[s]);
        n_edges = state.edges().size();
        n_triangles = state.triangles().size();
        tl.n_edges.push_back(static_cast<int64_t>(n_edges));
        tl.n_triangles.push_back(static_cast<int64_t>(n_triangles));
        if (i + 1 < sp.n_splits) {
            const int64_t next = sp.vsid[i + 1];
            if (0 <= next && next < state.n_vertices()) old_position = state.positions()[next];
        }
    });
    return tl;
}

}  // namespace armesh
