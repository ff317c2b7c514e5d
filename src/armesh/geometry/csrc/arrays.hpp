// Plain views of the NumPy arrays the bindings receive, and the checks that turn bad
// input into std::invalid_argument (a Python ValueError) before any index is used.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace armesh {

using Vec3 = std::array<double, 3>;

// A canonical complex as the Python side stores it (SimplicialComplex): sorted rows,
// unique and lexicographically ordered, the edges of every triangle among the edges.
struct ComplexView {
    const double* vertices = nullptr;  // (n, 3)
    const int64_t* edges = nullptr;    // (n_edges, 2)
    const int64_t* triangles = nullptr;  // (n_triangles, 3)
    int64_t n = 0, n_edges = 0, n_triangles = 0;

    Vec3 point(int64_t v) const { return {vertices[3 * v], vertices[3 * v + 1], vertices[3 * v + 2]}; }
};

inline void require(bool ok, const char* message) {
    if (!ok) throw std::invalid_argument(message);
}

[[noreturn]] inline void fail(const std::string& message) { throw std::invalid_argument(message); }

// Rows of `width` indices, each strictly ascending, in [0, n), strictly increasing in
// lexicographic order (so unique). Messages are built only on failure (this runs per row).
inline void check_canonical_rows(const int64_t* rows, int64_t count, int width, int64_t n,
                                 const char* name) {
    const std::string row_name = std::string(name);
    for (int64_t i = 0; i < count; ++i) {
        const int64_t* r = rows + width * i;
        for (int k = 0; k < width; ++k)
            if (r[k] < 0 || r[k] >= n)
                fail(row_name + " index out of range: row " + std::to_string(i) + " holds " +
                     std::to_string(r[k]) + " but the complex has " + std::to_string(n) +
                     " vertices");
        for (int k = 1; k < width; ++k)
            if (r[k - 1] >= r[k])
                fail(row_name + " row " + std::to_string(i) +
                     " is not sorted ascending without repeats");
        if (i > 0) {
            const int64_t* p = rows + width * (i - 1);
            bool increasing = false;
            for (int k = 0; k < width; ++k) {
                if (p[k] != r[k]) { increasing = p[k] < r[k]; break; }
            }
            if (!increasing)
                fail(row_name + " rows are not unique and sorted (row " + std::to_string(i) + ")");
        }
    }
}

inline void check_finite(const double* values, int64_t count, const char* name) {
    for (int64_t i = 0; i < count; ++i)
        if (!std::isfinite(values[i]))
            fail(std::string(name) + " hold NaN or infinite values (first at flat index " +
                 std::to_string(i) + ")");
}

}  // namespace armesh
