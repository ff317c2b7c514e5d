#include "replay.hpp"

#include <algorithm>

#include "canonical.hpp"

namespace armesh {

namespace {

// The edge labels a triangle label rules out for its edges through the split vertex.
bool forbidden(uint8_t triangle_label, uint8_t edge_label) {
    if (triangle_label == F0) return edge_label == E1;
    if (triangle_label == F1) return edge_label == E0;
    return edge_label == E0 || edge_label == E1;
}

}  // namespace

bool labels_fit(const uint8_t* topo, size_t n_topo, const Star& star) {
    const size_t n_e = star.edge_ids.size(), n_t = star.triangle_ids.size();
    if (n_topo != 1 + n_e + n_t || topo[0] > V1) return false;
    for (size_t i = 0; i < n_e; ++i) {
        const uint8_t lab = topo[1 + i];
        if (lab < E0 || lab > E3 || (lab == E3 && topo[0] == V0)) return false;
    }
    for (size_t j = 0; j < n_t; ++j) {
        const uint8_t lab = topo[1 + n_e + j];
        if (lab < F0 || lab > F2) return false;
        for (int32_t k : star.triangle_edges[j])
            if (k < 0 || forbidden(lab, topo[1 + k])) return false;
    }
    return true;
}

std::string check_labels(const uint8_t* topo, size_t n_topo, const Star& star) {
    using std::to_string;
    const size_t n_e = star.edge_ids.size(), n_t = star.triangle_ids.size();
    if (n_topo != 1 + n_e + n_t)
        return "topo has " + to_string(n_topo) + " labels but the star has 1 vertex, " +
               to_string(n_e) + " edges and " + to_string(n_t) + " triangles";
    if (topo[0] != V0 && topo[0] != V1)
        return "vertex label " + to_string(topo[0]) + " is not V0 (0) or V1 (1)";
    for (size_t i = 0; i < n_e; ++i) {
        const uint8_t lab = topo[1 + i];
        if (lab < E0 || lab > E3)
            return "edge label " + to_string(lab) + " at star edge " + to_string(i) +
                   " is not in E0..E3 (2..5)";
        if (lab == E3 && topo[0] == V0)
            return "rule 1: star edge " + to_string(i) + " is E3 but the vertex is V0";
    }
    for (size_t j = 0; j < n_t; ++j) {
        const uint8_t lab = topo[1 + n_e + j];
        if (lab < F0 || lab > F2)
            return "triangle label " + to_string(lab) + " at star triangle " + to_string(j) +
                   " is not in F0..F2 (6..8)";
        for (int m = 0; m < 2; ++m) {
            const int64_t other = star.triangle_others[j][m];
            const int32_t k = star.triangle_edges[j][m];
            if (k < 0) return "star triangle " + to_string(j) + " has no star edge to " + to_string(other);
            if (forbidden(lab, topo[1 + k]))
                return "rule " + to_string(lab - F0 + 2) + ": star triangle " + to_string(j) +
                       " is F" + to_string(lab - F0) + " but its edge to vertex " +
                       to_string(other) + " is E" + to_string(topo[1 + k] - E0);
        }
    }
    return {};
}

Replay::Replay(const Vec3& root) : positions_{root}, star_slot_{-1} {
    edges_of_.add_list(8);
    triangles_of_.add_list(8);
}

void Replay::reserve(int64_t n_vertices, int64_t n_edges, int64_t n_triangles) {
    positions_.reserve(static_cast<size_t>(n_vertices));
    star_slot_.reserve(static_cast<size_t>(n_vertices));
    edges_.reserve(static_cast<size_t>(n_edges));
    triangles_.reserve(static_cast<size_t>(n_triangles));
    // every edge is in two lists, every triangle in three; each new vertex's lists get
    // room for its star, about as much again
    edges_of_.reserve(n_vertices, 4 * n_edges + 8 * n_vertices);
    triangles_of_.reserve(n_vertices, 6 * n_triangles + 8 * n_vertices);
}

void Replay::star(int64_t v, Star& out) const {
    out.edge_ids.assign(edges_of_.begin(v), edges_of_.end(v));
    out.triangle_ids.assign(triangles_of_.begin(v), triangles_of_.end(v));
    out.edge_others.clear();
    out.triangle_others.clear();
    out.triangle_edges.clear();
    for (int32_t e : out.edge_ids) {
        const auto [a, b] = edges_[e];
        const int32_t other = a == v ? b : a;
        // the first edge to a vertex counts (two edges to one vertex: a corrupt complex)
        if (star_slot_[other] < 0) star_slot_[other] = static_cast<int32_t>(out.edge_others.size());
        out.edge_others.push_back(other);
    }
    for (int32_t f : out.triangle_ids) {
        const auto [a, b, c] = triangles_[f];
        const std::array<int32_t, 2> others = a == v ? std::array<int32_t, 2>{b, c}
                                              : b == v ? std::array<int32_t, 2>{a, c}
                                                       : std::array<int32_t, 2>{a, b};
        out.triangle_others.push_back(others);
        out.triangle_edges.push_back({star_slot_[others[0]], star_slot_[others[1]]});
    }
    for (int32_t other : out.edge_others) star_slot_[other] = -1;
}

void Replay::prefetch_slots(int64_t v) const {
    if (v < 0 || v >= n_vertices()) return;
    edges_of_.prefetch_slot(v);
    triangles_of_.prefetch_slot(v);
    prefetch(&positions_[v]);
}

void Replay::prefetch_lists(int64_t v) const {
    if (v < 0 || v >= n_vertices()) return;
    edges_of_.prefetch_ids(v);
    triangles_of_.prefetch_ids(v);
}

void Replay::prefetch_star(int64_t v) const {
    if (v < 0 || v >= n_vertices()) return;
    for (const int32_t* e = edges_of_.begin(v); e != edges_of_.end(v); ++e) prefetch(&edges_[*e]);
    for (const int32_t* f = triangles_of_.begin(v); f != triangles_of_.end(v); ++f)
        prefetch(&triangles_[*f]);
}

void Replay::add_edge(int32_t u, int32_t v) {
    const int64_t id = static_cast<int64_t>(edges_.size());
    edges_of_.push_back(u, id);  // the largest id yet: appending keeps the lists ascending
    edges_of_.push_back(v, id);
    edges_.push_back({u, v});
}

void Replay::add_triangle(int32_t u, int32_t v, int32_t w) {
    const int64_t id = static_cast<int64_t>(triangles_.size());
    for (int32_t x : {u, v, w}) triangles_of_.push_back(x, id);
    triangles_.push_back({u, v, w});
}

// psc.Replay.apply's effect, in an order that only ever appends to the id lists: the
// simplices that move to the new vertex t keep their (older) ids, so t's lists are the
// moved ids, ascending in star order, then the new ids; s keeps the rest of its star and
// gets new ids after it. New simplices are numbered in the reference's order (the V1
// edge, then per star edge its new edge and E3 triangle, then the F2 triangles).
void Replay::apply(int64_t s, bool midpoint, const Vec3& d, const uint8_t* topo,
                   const Star& star) {
    if (n_vertices() >= IdLists::max_id)
        fail("the complex is too large for the core (over 2^31 vertices)");
    const int32_t t = static_cast<int32_t>(n_vertices()), s32 = static_cast<int32_t>(s);
    const size_t n_e = star.edge_ids.size(), n_t = star.triangle_ids.size();
    const auto [kept, moved] = split_positions(positions_[s], d, midpoint);
    positions_[s] = kept;
    positions_.push_back(moved);
    star_slot_.push_back(-1);
    // room for the whole star, so t's lists rarely move
    edges_of_.add_list(static_cast<uint32_t>(std::min<size_t>(n_e + 2, 1u << 20)));
    triangles_of_.add_list(static_cast<uint32_t>(std::min<size_t>(n_t + n_e + 2, 1u << 20)));
    edges_of_.clear(s);
    triangles_of_.clear(s);
    for (size_t k = 0; k < n_e; ++k) {
        const int32_t e = star.edge_ids[k];
        if (topo[1 + k] == E1) {
            edges_[e] = {t, star.edge_others[k]};
            edges_of_.push_back(t, e);
        } else {
            edges_of_.push_back(s, e);
        }
    }
    for (size_t k = 0; k < n_t; ++k) {
        const int32_t f = star.triangle_ids[k];
        if (topo[1 + n_e + k] == F1) {
            const auto [a, b] = star.triangle_others[k];
            triangles_[f] = {t, a, b};
            triangles_of_.push_back(t, f);
        } else {
            triangles_of_.push_back(s, f);
        }
    }
    if (topo[0] == V1) add_edge(s32, t);
    for (size_t k = 0; k < n_e; ++k) {
        const uint8_t lab = topo[1 + k];
        if (lab >= E2) {
            add_edge(t, star.edge_others[k]);
            if (lab == E3) add_triangle(s32, t, star.edge_others[k]);
        }
    }
    for (size_t k = 0; k < n_t; ++k)
        if (topo[1 + n_e + k] == F2) {
            const auto [a, b] = star.triangle_others[k];
            add_triangle(t, a, b);
        }
}

std::vector<int64_t> Replay::canonical_edges() const { return canonical(edges_, n_vertices()); }

std::vector<int64_t> Replay::canonical_triangles() const {
    return canonical(triangles_, n_vertices());
}

}  // namespace armesh
