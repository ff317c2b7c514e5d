#include "gslim.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace armesh {

namespace {

constexpr double INF = std::numeric_limits<double>::infinity();

// Equality of ids and of triangles written out: std::array's operator== is a memcmp
// call per comparison here, and these scans run several times per collapse.
inline bool same(int32_t x, int32_t y) { return x == y; }
inline bool same(const Tri& x, const Tri& y) { return x[0] == y[0] && x[1] == y[1] && x[2] == y[2]; }

template <class T>
typename std::vector<T>::const_iterator find_in(const std::vector<T>& items, const T& x) {
    auto it = items.begin();
    while (it != items.end() && !same(*it, x)) ++it;
    return it;
}

template <class T>
bool contains(const std::vector<T>& items, const T& x) {
    return find_in(items, x) != items.end();
}

template <class T>
void discard(std::vector<T>& items, const T& x) {  // set semantics: order is free
    auto it = items.begin() + (find_in(items, x) - items.begin());
    if (it != items.end()) {
        *it = items.back();
        items.pop_back();
    }
}

template <class T>
void insert(std::vector<T>& items, const T& x) {
    if (!contains(items, x)) items.push_back(x);
}

bool has_vertex(const Tri& tri, int32_t v) { return tri[0] == v || tri[1] == v || tri[2] == v; }

Tri sorted3(int32_t a, int32_t b, int32_t c) {
    if (a > b) std::swap(a, b);
    if (b > c) {
        std::swap(b, c);
        if (a > b) std::swap(a, b);
    }
    return {a, b, c};
}

std::array<int32_t, 2> far_pair(const Tri& tri, int32_t v) {
    return tri[0] == v ? std::array<int32_t, 2>{tri[1], tri[2]}
           : tri[1] == v ? std::array<int32_t, 2>{tri[0], tri[2]}
                         : std::array<int32_t, 2>{tri[0], tri[1]};
}

Vec3 midpoint(const Vec3& a, const Vec3& b) {
    return {(a[0] + b[0]) * 0.5, (a[1] + b[1]) * 0.5, (a[2] + b[2]) * 0.5};
}

Vec3 normal(const Vec3& a, const Vec3& b, const Vec3& c) { return cross(sub(b, a), sub(c, a)); }

}  // namespace

GSlimRun::GSlimRun(const ComplexView& sc, const GSlimOptions& options) : options_(options) {
    require(sc.n > 0, "cannot simplify an empty complex");
    require(sc.n < std::numeric_limits<int32_t>::max() / 2, "too many vertices");
    check_finite(sc.vertices, 3 * sc.n, "vertices");
    check_canonical_rows(sc.edges, sc.n_edges, 2, sc.n, "edge");
    check_canonical_rows(sc.triangles, sc.n_triangles, 3, sc.n, "triangle");
    const EdgeIndex index(sc);
    const EdgeTriangles et = edge_triangles(sc, index);  // also checks the closure
    const std::vector<Quadric> quadrics =
        vertex_quadrics(sc, edge_penalty_weights(sc, et, options.sharp_cos), options.penalties);

    const int32_t n = static_cast<int32_t>(sc.n);
    geo_.resize(n);
    for (int32_t v = 0; v < n; ++v) geo_[v] = {sc.point(v), quadrics[v]};
    nbr_.resize(n);
    tris_.resize(n);
    cand_.resize(n);
    alive_.assign(n, 1);
    version_.assign(n, 0);
    parent_.resize(n);
    n_alive_ = n;
    for (int32_t v = 0; v < n; ++v) parent_[v] = v;
    for (int64_t e = 0; e < sc.n_edges; ++e) {
        const int32_t a = static_cast<int32_t>(sc.edges[2 * e]);
        const int32_t b = static_cast<int32_t>(sc.edges[2 * e + 1]);
        nbr_[a].push_back(b);
        nbr_[b].push_back(a);
        const int32_t ra = root(a), rb = root(b);
        if (ra != rb) parent_[std::max(ra, rb)] = std::min(ra, rb);
    }
    for (int64_t f = 0; f < sc.n_triangles; ++f) {
        const int64_t* t = sc.triangles + 3 * f;
        const Tri tri{static_cast<int32_t>(t[0]), static_cast<int32_t>(t[1]),
                      static_cast<int32_t>(t[2])};
        for (int32_t v : tri) tris_[v].push_back(tri);
    }
    pairs_.reserve(static_cast<size_t>(sc.n_edges));
    for (int64_t e = 0; e < sc.n_edges; ++e)
        add_candidate(static_cast<int32_t>(sc.edges[2 * e]), static_cast<int32_t>(sc.edges[2 * e + 1]));
}

int32_t GSlimRun::root(int32_t v) {
    while (parent_[v] != v) {
        parent_[v] = parent_[parent_[v]];
        v = parent_[v];
    }
    return v;
}

int32_t GSlimRun::new_pair(int32_t first, int32_t second) {
    int32_t id;
    if (!free_pairs_.empty()) {
        id = free_pairs_.back();
        free_pairs_.pop_back();
    } else {
        id = static_cast<int32_t>(pairs_.size());
        pairs_.emplace_back();
    }
    pairs_[id] = {first, second, 2, 0.0};
    return id;
}

void GSlimRun::free_pair(int32_t pair) {
    heap_.remove(pair);
    free_pairs_.push_back(pair);
}

void GSlimRun::add_candidate(int32_t a, int32_t b) {
    const int32_t id = new_pair(a, b);
    cand_[a].push_back({b, id});
    cand_[b].push_back({a, id});
    update(id, false);
}

void GSlimRun::add_pairs(const int64_t* pairs, int64_t count) {
    for (int64_t i = 0; i < count; ++i) {
        int64_t a = pairs[2 * i], b = pairs[2 * i + 1];
        if (!(0 <= a && a < n_input() && 0 <= b && b < n_input() && a != b))
            fail("pair " + std::to_string(i) + " is not two distinct vertex ids");
        if (a > b) std::swap(a, b);
        if (!alive_[a] || !alive_[b]) fail("pair " + std::to_string(i) + " names a removed vertex");
        const auto& slots = cand_[a];
        const bool known = std::any_of(slots.begin(), slots.end(),
                                       [&](const CandidateSlot& c) { return c.other == b; });
        if (known) continue;
        add_candidate(static_cast<int32_t>(a), static_cast<int32_t>(b));
    }
}

// ------------------------------------------------------------------ cost
void GSlimRun::update(int32_t id, bool infinite_cost) {
    Pair& pair = pairs_[id];
    const int32_t a = pair.first, b = pair.second;
    Quadric q;
    for (int i = 0; i < 10; ++i) q[i] = geo_[a].quad[i] + geo_[b].quad[i];
    const Vec3& pa = geo_[a].pos;
    const Vec3& pb = geo_[b].pos;
    const Vec3 mid = midpoint(pa, pb);
    double best = quadric_value(q, mid[0], mid[1], mid[2]);
    int32_t where = 2;
    const double cb = quadric_value(q, pb[0], pb[1], pb[2]);
    if (cb < best) { best = cb; where = 1; }
    const double ca = quadric_value(q, pa[0], pa[1], pa[2]);
    if (ca < best) { best = ca; where = 0; }
    if (options_.topology_penalty != 1.0 && root(a) != root(b)) best = best * options_.topology_penalty;
    if (infinite_cost) best = INF;
    pair.where = where;
    pair.cost = best;
    PairKey key{0.0, 0.0, 0, a, b};
    if (best <= options_.tie_tolerance) key.key = -INF;
    else if (options_.cost_bins && best != INF) key.key = std::floor(std::log2(best) * options_.cost_bins);
    else key.key = best;
    if (options_.tie_break != NO_TIE_KEY) {
        const double dx = pa[0] - pb[0], dy = pa[1] - pb[1], dz = pa[2] - pb[2];
        key.length2 = dx * dx + dy * dy + dz * dz;
        if (options_.tie_break == SMALL_STAR)
            key.star_size = static_cast<int32_t>(nbr_[a].size() + nbr_[b].size() + tris_[a].size() +
                                                 tris_[b].size());
    }
    heap_.set(id, key);
}

// ------------------------------------------------------------- flip test
bool GSlimRun::flips(int32_t s, int32_t t, const Vec3& p) const {
    const double limit = options_.flip_min_cos;
    const int32_t ends[2][2] = {{s, t}, {t, s}};
    for (const auto& [v, other] : ends) {
        for (const Tri& tri : tris_[v]) {
            if (has_vertex(tri, other)) continue;
            const Vec3& a = geo_[tri[0]].pos;
            const Vec3& b = geo_[tri[1]].pos;
            const Vec3& c = geo_[tri[2]].pos;
            const Vec3 n0 = normal(a, b, c);
            const Vec3 n1 = normal(tri[0] == v ? p : a, tri[1] == v ? p : b, tri[2] == v ? p : c);
            const double d = n0[0] * n1[0] + n0[1] * n1[1] + n0[2] * n1[2];
            const double norms = std::sqrt((n0[0] * n0[0] + n0[1] * n0[1] + n0[2] * n0[2]) *
                                           (n1[0] * n1[0] + n1[1] * n1[1] + n1[2] * n1[2]));
            if (norms > 0.0 && d < limit * norms) return true;
        }
    }
    return false;
}

// ------------------------------------------------------------------ loop
bool GSlimRun::run(int64_t stop_at, int64_t max_collapses) {
    int64_t done = 0;
    while (n_alive_ > stop_at && done < max_collapses) {
        if (heap_.empty()) return false;
        const int32_t id = heap_.top();
        heap_.pop();
        const Pair pair = pairs_[id];
        const int32_t s = pair.where == 1 ? pair.second : pair.first;
        const int32_t t = pair.where == 1 ? pair.first : pair.second;
        const Vec3 p =
            pair.where == 2 ? midpoint(geo_[pair.first].pos, geo_[pair.second].pos) : geo_[s].pos;
        if (pair.cost != INF && flips(s, t, p)) {
            update(id, true);  // postponed until one of its vertices changes
            continue;
        }
        collapse(s, t, pair.where == 2, p, pair.cost);
        ++done;
    }
    return true;
}

void GSlimRun::collapse(int32_t s, int32_t t, bool midpoint, const Vec3& p, double cost) {
    const Vec3& pt = geo_[t].pos;
    collapses_.push_back({s, t, midpoint, static_cast<uint8_t>(contains(nbr_[s], t) ? V1 : V0), p,
                          {pt[0] - p[0], pt[1] - p[1], pt[2] - p[2]}, cost,
                          static_cast<int64_t>(edge_far_.size()),
                          static_cast<int64_t>(tri_far_.size())});
    record_labels(s, t);
    move_topology(s, t);
    geo_[s].pos = p;
    for (int i = 0; i < 10; ++i) geo_[s].quad[i] = geo_[s].quad[i] + geo_[t].quad[i];
    alive_[t] = 0;
    --n_alive_;
    ++version_[s];
    parent_[root(t)] = root(s);
    move_candidates(s, t);
}

// Labels of the reverse split, from the complex before the collapse.
void GSlimRun::record_labels(int32_t s, int32_t t) {
    const auto& ns = nbr_[s];
    const auto& nt = nbr_[t];
    const auto& ts = tris_[s];
    const auto& tt = tris_[t];
    for (int32_t x : ns) {
        if (x == t) continue;
        edge_far_.push_back(x);
        edge_labels_.push_back(!contains(nt, x) ? E0 : (contains(ts, sorted3(s, t, x)) ? E3 : E2));
    }
    for (int32_t x : nt) {
        if (x == s || contains(ns, x)) continue;
        edge_far_.push_back(x);
        edge_labels_.push_back(E1);
    }
    const size_t first = tri_far_.size();
    for (const Tri& tri : ts) {
        if (has_vertex(tri, t)) continue;
        const auto far = far_pair(tri, s);
        tri_far_.push_back(far);
        tri_labels_.push_back(contains(tt, sorted3(t, far[0], far[1])) ? F2 : F0);
    }
    const size_t from_s = tri_far_.size();
    for (const Tri& tri : tt) {
        if (has_vertex(tri, s)) continue;
        const auto far = far_pair(tri, t);
        if (std::find(tri_far_.begin() + first, tri_far_.begin() + from_s, far) !=
            tri_far_.begin() + from_s)
            continue;
        tri_far_.push_back(far);
        tri_labels_.push_back(F1);
    }
}

// t's simplices move to s; degenerate ones drop, duplicates merge.
void GSlimRun::move_topology(int32_t s, int32_t t) {
    auto& ns = nbr_[s];
    auto& nt = nbr_[t];
    for (int32_t x : nt) {
        discard(nbr_[x], t);
        if (x != s) {
            insert(nbr_[x], s);
            insert(ns, x);
        }
    }
    discard(ns, t);
    nt.clear();
    nt.shrink_to_fit();
    auto& ts = tris_[s];
    auto& tt = tris_[t];
    for (const Tri& tri : tt) {
        for (int32_t v : tri)
            if (v != t) discard(tris_[v], tri);
        if (has_vertex(tri, s)) continue;
        const Tri moved = sorted3(tri[0] == t ? s : tri[0], tri[1] == t ? s : tri[1],
                                  tri[2] == t ? s : tri[2]);
        if (!contains(ts, moved))
            for (int32_t v : moved) tris_[v].push_back(moved);
    }
    tt.clear();
    tt.shrink_to_fit();
}

// t's pairs move to s in the same slot; s's own pair wins a clash.
void GSlimRun::move_candidates(int32_t s, int32_t t) {
    auto& cs = cand_[s];
    auto drop = [](std::vector<CandidateSlot>& slots, int32_t v) {
        for (size_t i = 0; i < slots.size(); ++i)
            if (slots[i].other == v) {
                slots[i] = slots.back();
                slots.pop_back();
                return;
            }
    };
    std::vector<CandidateSlot> of_t;
    of_t.swap(cand_[t]);
    for (const CandidateSlot& slot : of_t) {
        const int32_t x = slot.other;
        drop(cand_[x], t);
        const bool clash = x == s || std::any_of(cs.begin(), cs.end(), [&](const CandidateSlot& c) {
                               return c.other == x;
                           });
        if (clash) {
            free_pair(slot.pair);
            continue;
        }
        Pair& pair = pairs_[slot.pair];
        if (pair.first == t) pair.first = s; else pair.second = s;
        cs.push_back({x, slot.pair});
        cand_[x].push_back({s, slot.pair});
    }
    for (const CandidateSlot& slot : cs) update(slot.pair, false);
}

// ------------------------------------------------------------- results
void GSlimRun::current_simplices(std::vector<std::array<int64_t, 2>>& edges,
                                 std::vector<std::array<int64_t, 3>>& triangles) const {
    edges.clear();
    triangles.clear();
    for (int32_t a = 0; a < static_cast<int32_t>(geo_.size()); ++a) {
        if (!alive_[a]) continue;
        for (int32_t b : nbr_[a])
            if (a < b) edges.push_back({a, b});
        for (const Tri& tri : tris_[a])
            if (tri[0] == a) triangles.push_back({tri[0], tri[1], tri[2]});
    }
}

std::vector<int64_t> GSlimRun::psc_vertex_ids() const {
    if (n_alive_ != 1) throw std::logic_error("the run has not reached one vertex");
    const int64_t n = n_input();
    std::vector<int64_t> ids(n, 0);
    for (size_t k = 0; k < collapses_.size(); ++k) ids[collapses_[k].t] = n - 1 - static_cast<int64_t>(k);
    for (int64_t v = 0; v < n; ++v)
        if (alive_[v]) ids[v] = 0;
    return ids;
}

SplitArrays GSlimRun::to_splits() const {
    const std::vector<int64_t> psc_id = psc_vertex_ids();
    const int64_t n = n_input();
    std::vector<int64_t> input_id(n);
    for (int64_t v = 0; v < n; ++v) input_id[psc_id[v]] = v;
    SplitArrays out;
    out.root = geo_[input_id[0]].pos;
    const size_t k_splits = collapses_.size();
    out.vsid.reserve(k_splits);
    out.midpoint.reserve(k_splits);
    out.offset.reserve(3 * k_splits);
    out.topo_offsets.reserve(k_splits + 1);
    out.topo_offsets.push_back(0);
    Replay state(out.root);
    Star star;
    std::vector<uint8_t> topo;
    for (size_t k = k_splits; k-- > 0;) {
        const CollapseRecord& col = collapses_[k];
        const int64_t edges_end = k + 1 < k_splits ? collapses_[k + 1].edges_begin
                                                   : static_cast<int64_t>(edge_far_.size());
        const int64_t tris_end = k + 1 < k_splits ? collapses_[k + 1].triangles_begin
                                                  : static_cast<int64_t>(tri_far_.size());
        const int64_t s = psc_id[col.s];
        state.star(s, star);
        topo.assign(1, col.vertex_label);
        for (int64_t a : star.edge_others) {
            const int32_t x = static_cast<int32_t>(input_id[a]);
            int64_t i = col.edges_begin;
            while (i < edges_end && edge_far_[i] != x) ++i;
            if (i == edges_end) throw std::logic_error("internal: a star edge has no label");
            topo.push_back(edge_labels_[i]);
        }
        for (const auto& [a, b] : star.triangle_others) {
            int32_t x = static_cast<int32_t>(input_id[a]), y = static_cast<int32_t>(input_id[b]);
            if (x > y) std::swap(x, y);
            int64_t i = col.triangles_begin;
            while (i < tris_end && !(tri_far_[i][0] == x && tri_far_[i][1] == y)) ++i;
            if (i == tris_end) throw std::logic_error("internal: a star triangle has no label");
            topo.push_back(tri_labels_[i]);
        }
        state.apply(s, col.midpoint, col.offset, topo.data(), star);
        out.vsid.push_back(s);
        out.midpoint.push_back(col.midpoint ? 1 : 0);
        out.offset.insert(out.offset.end(), col.offset.begin(), col.offset.end());
        out.topo.insert(out.topo.end(), topo.begin(), topo.end());
        out.topo_offsets.push_back(static_cast<int64_t>(out.topo.size()));
    }
    return out;
}

}  // namespace armesh
