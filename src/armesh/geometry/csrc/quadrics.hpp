// Fundamental quadrics of points, edges and triangles, accumulated per vertex.
//
// Every expression mirrors geometry/gslim.py term for term and in the same order
// (the build turns off FMA contraction), so both implementations give the same bits.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "arrays.hpp"

namespace armesh {

// a00 a01 a02 a11 a12 a22 b0 b1 b2 c: Q(x) = x'Ax + 2b'x + c
using Quadric = std::array<double, 10>;

inline Vec3 sub(const Vec3& u, const Vec3& v) { return {u[0] - v[0], u[1] - v[1], u[2] - v[2]}; }

inline Vec3 cross(const Vec3& u, const Vec3& v) {
    return {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
}

inline double dot(const Vec3& u, const Vec3& v) { return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]; }

// Q(x) clamped at 0, with the same grouping as GSlim._entry's `value`.
inline double quadric_value(const Quadric& q, double x, double y, double z) {
    const double v = (x * (q[0] * x + 2.0 * (q[1] * y + q[2] * z + q[6])) +
                      y * (q[3] * y + 2.0 * (q[4] * z + q[7])) + z * (q[5] * z + 2.0 * q[8]) + q[9]);
    return v > 0.0 ? v : 0.0;
}

// Where each edge's first two triangles are (in triangle order), and how many it has.
struct EdgeTriangles {
    std::vector<int64_t> count, first, second;
};

// Lookup of edge ids in canonical edge rows: rows starting at vertex a are contiguous.
class EdgeIndex {
public:
    explicit EdgeIndex(const ComplexView& sc);
    int64_t find(int64_t a, int64_t b) const;  // -1 when (a, b), a < b, is no edge

private:
    const ComplexView& sc_;
    std::vector<int64_t> start_;  // rows of vertex a: start_[a] .. start_[a + 1]
};

EdgeTriangles edge_triangles(const ComplexView& sc, const EdgeIndex& index);

// Factor of the edge penalty per edge (see edge_penalty_weights in gslim.py).
std::vector<double> edge_penalty_weights(const ComplexView& sc, const EdgeTriangles& et,
                                         double cos0);

std::vector<Quadric> vertex_quadrics(const ComplexView& sc, const std::vector<double>& edge_weights,
                                     const std::array<double, 3>& penalties);

}  // namespace armesh
