// Connected components of a vertex graph, numbered as scipy's connected_components
// numbers them (undirected): in the order of each component's lowest vertex. In the core
// so that a command that only counts components need not import scipy (about 0.3 s).
#pragma once

#include <cstdint>
#include <vector>

namespace armesh {

// `edges`: n_edges rows of two vertex ids in [0, n) (checked; invalid_argument if not).
std::vector<int64_t> component_labels(int64_t n, const int64_t* edges, int64_t n_edges);

}  // namespace armesh
