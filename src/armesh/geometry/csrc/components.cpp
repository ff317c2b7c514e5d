#include "components.hpp"

#include <string>

#include "arrays.hpp"

namespace armesh {

std::vector<int64_t> component_labels(int64_t n, const int64_t* edges, int64_t n_edges) {
    std::vector<int64_t> parent(static_cast<size_t>(n));
    for (int64_t v = 0; v < n; ++v) parent[v] = v;
    auto find = [&](int64_t v) {
        while (parent[v] != v) {
            parent[v] = parent[parent[v]];  // path halving
            v = parent[v];
        }
        return v;
    };
    for (int64_t e = 0; e < n_edges; ++e) {
        const int64_t a = edges[2 * e], b = edges[2 * e + 1];
        if (a < 0 || a >= n || b < 0 || b >= n)
            fail("edge index out of range: row " + std::to_string(e) + " but the complex has " +
                 std::to_string(n) + " vertices");
        const int64_t ra = find(a), rb = find(b);
        if (ra != rb) parent[ra < rb ? rb : ra] = ra < rb ? ra : rb;
    }
    // scanning the vertices in order meets each component first at its lowest vertex
    std::vector<int64_t> label_of_root(static_cast<size_t>(n), -1), labels(static_cast<size_t>(n));
    int64_t next = 0;
    for (int64_t v = 0; v < n; ++v) {
        const int64_t r = find(v);
        if (label_of_root[r] < 0) label_of_root[r] = next++;
        labels[v] = label_of_root[r];
    }
    return labels;
}

}  // namespace armesh
