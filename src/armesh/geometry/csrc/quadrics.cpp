#include "quadrics.hpp"

#include <algorithm>
#include <cmath>

namespace armesh {

EdgeIndex::EdgeIndex(const ComplexView& sc) : sc_(sc), start_(sc.n + 1, 0) {
    for (int64_t e = 0; e < sc.n_edges; ++e) ++start_[sc.edges[2 * e] + 1];
    for (int64_t v = 0; v < sc.n; ++v) start_[v + 1] += start_[v];
}

int64_t EdgeIndex::find(int64_t a, int64_t b) const {
    int64_t lo = start_[a], hi = start_[a + 1];
    while (lo < hi) {
        const int64_t mid = (lo + hi) / 2;
        const int64_t other = sc_.edges[2 * mid + 1];
        if (other == b) return mid;
        if (other < b) lo = mid + 1; else hi = mid;
    }
    return -1;
}

EdgeTriangles edge_triangles(const ComplexView& sc, const EdgeIndex& index) {
    EdgeTriangles et{std::vector<int64_t>(sc.n_edges, 0), std::vector<int64_t>(sc.n_edges, -1),
                     std::vector<int64_t>(sc.n_edges, -1)};
    for (int64_t f = 0; f < sc.n_triangles; ++f) {
        const int64_t* t = sc.triangles + 3 * f;
        const int64_t pairs[3][2] = {{t[0], t[1]}, {t[0], t[2]}, {t[1], t[2]}};
        for (const auto& p : pairs) {
            const int64_t e = index.find(p[0], p[1]);
            if (e < 0)
                fail("triangle " + std::to_string(f) + " has an edge missing from the edges "
                     "(the closure must hold)");
            const int64_t k = et.count[e]++;
            if (k == 0) et.first[e] = f; else if (k == 1) et.second[e] = f;
        }
    }
    return et;
}

std::vector<double> edge_penalty_weights(const ComplexView& sc, const EdgeTriangles& et,
                                         double cos0) {
    std::vector<double> weights(sc.n_edges, 0.0);
    for (int64_t e = 0; e < sc.n_edges; ++e) {
        if (et.count[e] != 2) { weights[e] = 1.0; continue; }
        const int64_t a = sc.edges[2 * e], b = sc.edges[2 * e + 1];
        const int64_t* t1 = sc.triangles + 3 * et.first[e];
        const int64_t* t2 = sc.triangles + 3 * et.second[e];
        const int64_t c = t1[0] + t1[1] + t1[2] - a - b, d = t2[0] + t2[1] + t2[2] - a - b;
        const Vec3 pa = sc.point(a), pb = sc.point(b);
        const Vec3 n1 = cross(sub(pb, pa), sub(sc.point(c), pa));
        const Vec3 n2 = cross(sub(pa, pb), sub(sc.point(d), pb));
        const double norms = std::sqrt(dot(n1, n1)) * std::sqrt(dot(n2, n2));
        const double cos = norms > 0 ? dot(n1, n2) / norms : 1.0;
        if (cos < cos0) weights[e] = std::min(std::max((cos0 - cos) / (cos0 + 1.0), 0.0), 1.0);
    }
    return weights;
}

namespace {

// The fundamental quadric of A * scale about `center`, every entry divided by `share`.
Quadric fundamental(std::array<double, 6> a, const Vec3& center, double scale, double share) {
    for (double& x : a) x = x * scale;
    const double x = center[0], y = center[1], z = center[2];
    const double b0 = -(a[0] * x + a[1] * y + a[2] * z);
    const double b1 = -(a[1] * x + a[3] * y + a[4] * z);
    const double b2 = -(a[2] * x + a[4] * y + a[5] * z);
    const double c = -(b0 * x + b1 * y + b2 * z);
    Quadric q{a[0], a[1], a[2], a[3], a[4], a[5], b0, b1, b2, c};
    if (share != 1.0)
        for (double& v : q) v = v / share;
    return q;
}

void add(Quadric& into, const Quadric& q) {
    for (int i = 0; i < 10; ++i) into[i] = into[i] + q[i];
}

}  // namespace

std::vector<Quadric> vertex_quadrics(const ComplexView& sc, const std::vector<double>& edge_weights,
                                     const std::array<double, 3>& penalties) {
    const double wv = penalties[0], we = penalties[1], wf = penalties[2];
    std::vector<Quadric> q(sc.n, Quadric{});
    if (wv > 0)
        for (int64_t v = 0; v < sc.n; ++v)
            add(q[v], fundamental({1.0, 0.0, 0.0, 1.0, 0.0, 1.0}, sc.point(v), wv, 1.0));
    if (we > 0 && sc.n_edges) {
        std::vector<std::pair<int64_t, Quadric>> per_edge;  // (edge, its share) for kept edges
        for (int64_t e = 0; e < sc.n_edges; ++e) {
            const double w = edge_weights[e] * we;
            if (!(w > 0)) continue;
            const Vec3 p0 = sc.point(sc.edges[2 * e]), p1 = sc.point(sc.edges[2 * e + 1]);
            const Vec3 vec = sub(p1, p0);
            const double length = std::sqrt(dot(vec, vec));
            const double unit = length > 0 ? length : 1.0;
            const Vec3 d{vec[0] / unit, vec[1] / unit, vec[2] / unit};
            const Vec3 center{(p0[0] + p1[0]) / 2, (p0[1] + p1[1]) / 2, (p0[2] + p1[2]) / 2};
            per_edge.emplace_back(e, fundamental({1.0 - d[0] * d[0], 0.0 - d[0] * d[1],
                                                  0.0 - d[0] * d[2], 1.0 - d[1] * d[1],
                                                  0.0 - d[1] * d[2], 1.0 - d[2] * d[2]},
                                                 center, length * w, 2.0));
        }
        // np.add.at order: every edge's first endpoint, then every edge's second
        for (int end = 0; end < 2; ++end)
            for (const auto& [e, qe] : per_edge) add(q[sc.edges[2 * e + end]], qe);
    }
    if (wf > 0 && sc.n_triangles) {
        std::vector<Quadric> per_triangle(sc.n_triangles);
        for (int64_t f = 0; f < sc.n_triangles; ++f) {
            const int64_t* t = sc.triangles + 3 * f;
            const Vec3 p0 = sc.point(t[0]), p1 = sc.point(t[1]), p2 = sc.point(t[2]);
            const Vec3 normal = cross(sub(p1, p0), sub(p2, p0));
            const double double_area = std::sqrt(dot(normal, normal));
            const double unit = double_area > 0 ? double_area : 1.0;
            const Vec3 n{normal[0] / unit, normal[1] / unit, normal[2] / unit};
            const Vec3 center{(p0[0] + p1[0] + p2[0]) / 3, (p0[1] + p1[1] + p2[1]) / 3,
                              (p0[2] + p1[2] + p2[2]) / 3};
            per_triangle[f] = fundamental({n[0] * n[0], n[0] * n[1], n[0] * n[2], n[1] * n[1],
                                           n[1] * n[2], n[2] * n[2]},
                                          center, double_area / 2 * wf, 3.0);
        }
        for (int corner = 0; corner < 3; ++corner)
            for (int64_t f = 0; f < sc.n_triangles; ++f)
                add(q[sc.triangles[3 * f + corner]], per_triangle[f]);
    }
    return q;
}

}  // namespace armesh
