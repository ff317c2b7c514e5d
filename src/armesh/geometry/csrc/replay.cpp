#include "replay.hpp"

#include <algorithm>

namespace armesh {

namespace {

void insert_sorted(std::vector<int64_t>& ids, int64_t id) {
    if (ids.empty() || ids.back() < id) ids.push_back(id);  // a new simplex: the largest id
    else ids.insert(std::lower_bound(ids.begin(), ids.end(), id), id);
}

void erase_sorted(std::vector<int64_t>& ids, int64_t id) {
    auto it = std::lower_bound(ids.begin(), ids.end(), id);
    if (it != ids.end() && *it == id) ids.erase(it);
}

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
        for (int64_t other : star.triangle_others[j]) {
            size_t k = 0;
            while (k < n_e && star.edge_others[k] != other) ++k;
            if (k == n_e || forbidden(lab, topo[1 + k])) return false;
        }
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
        for (int64_t other : star.triangle_others[j]) {
            size_t k = 0;
            while (k < n_e && star.edge_others[k] != other) ++k;
            if (k == n_e) return "star triangle " + to_string(j) + " has no star edge to " + to_string(other);
            if (forbidden(lab, topo[1 + k]))
                return "rule " + to_string(lab - F0 + 2) + ": star triangle " + to_string(j) +
                       " is F" + to_string(lab - F0) + " but its edge to vertex " +
                       to_string(other) + " is E" + to_string(topo[1 + k] - E0);
        }
    }
    return {};
}

Replay::Replay(const Vec3& root) : positions_{root}, vertex_edges_(1), vertex_triangles_(1) {}

void Replay::star(int64_t v, Star& out) const {
    out.edge_ids = vertex_edges_[v];
    out.triangle_ids = vertex_triangles_[v];
    out.edge_others.clear();
    out.triangle_others.clear();
    for (int64_t e : out.edge_ids) {
        const auto& [a, b] = edges_[e];
        out.edge_others.push_back(a == v ? b : a);
    }
    for (int64_t f : out.triangle_ids) {
        const auto& [a, b, c] = triangles_[f];
        out.triangle_others.push_back(a == v ? std::array<int64_t, 2>{b, c}
                                      : b == v ? std::array<int64_t, 2>{a, c}
                                               : std::array<int64_t, 2>{a, b});
    }
}

void Replay::add_edge(int64_t u, int64_t v) {
    const int64_t id = static_cast<int64_t>(edges_.size());
    insert_sorted(vertex_edges_[u], id);
    insert_sorted(vertex_edges_[v], id);
    edges_.push_back({u, v});
}

void Replay::add_triangle(int64_t u, int64_t v, int64_t w) {
    const int64_t id = static_cast<int64_t>(triangles_.size());
    for (int64_t x : {u, v, w}) insert_sorted(vertex_triangles_[x], id);
    triangles_.push_back({u, v, w});
}

void Replay::apply(int64_t s, bool midpoint, const Vec3& d, const uint8_t* topo,
                   const Star& star) {
    const int64_t t = n_vertices();
    const Vec3 ps = positions_[s];
    positions_.push_back({ps[0] + d[0], ps[1] + d[1], ps[2] + d[2]});
    if (midpoint) positions_[s] = {ps[0] - d[0], ps[1] - d[1], ps[2] - d[2]};
    vertex_edges_.emplace_back();
    vertex_triangles_.emplace_back();
    vertex_edges_.back().reserve(8);  // one allocation for a typical star, not four
    vertex_triangles_.back().reserve(8);
    if (topo[0] == V1) add_edge(s, t);
    const size_t n_e = star.edge_ids.size();
    for (size_t k = 0; k < n_e; ++k) {
        const int64_t e = star.edge_ids[k], a = star.edge_others[k];
        const uint8_t lab = topo[1 + k];
        if (lab == E1) {
            edges_[e] = {t, a};
            erase_sorted(vertex_edges_[s], e);
            insert_sorted(vertex_edges_[t], e);
        } else if (lab >= E2) {
            add_edge(t, a);
            if (lab == E3) add_triangle(s, t, a);
        }
    }
    for (size_t k = 0; k < star.triangle_ids.size(); ++k) {
        const int64_t f = star.triangle_ids[k];
        const auto [a, b] = star.triangle_others[k];
        const uint8_t lab = topo[1 + n_e + k];
        if (lab == F1) {
            triangles_[f] = {t, a, b};
            erase_sorted(vertex_triangles_[s], f);
            insert_sorted(vertex_triangles_[t], f);
        } else if (lab == F2) {
            add_triangle(t, a, b);
        }
    }
}

namespace {

// Rows sorted within, then in lexicographic order, duplicates dropped: a counting sort
// by the first vertex, then a sort of each (short) bucket.
template <size_t W>
std::vector<std::array<int64_t, W>> canonical(std::vector<std::array<int64_t, W>> rows,
                                              int64_t n_vertices) {
    for (auto& r : rows) std::sort(r.begin(), r.end());
    std::vector<int64_t> start(n_vertices + 1, 0);
    for (const auto& r : rows) ++start[r[0] + 1];
    for (int64_t v = 0; v < n_vertices; ++v) start[v + 1] += start[v];
    std::vector<std::array<int64_t, W>> out(rows.size());
    std::vector<int64_t> fill(start.begin(), start.end() - 1);
    for (const auto& r : rows) out[fill[r[0]]++] = r;
    for (int64_t v = 0; v < n_vertices; ++v)
        if (start[v + 1] - start[v] > 1) std::sort(out.begin() + start[v], out.begin() + start[v + 1]);
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
}

}  // namespace

std::vector<std::array<int64_t, 2>> Replay::canonical_edges() const {
    return canonical(edges_, n_vertices());
}

std::vector<std::array<int64_t, 3>> Replay::canonical_triangles() const {
    return canonical(triangles_, n_vertices());
}

}  // namespace armesh
