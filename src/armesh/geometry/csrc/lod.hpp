// A level of detail as the image of the full complex: a split's inverse unifies its two
// vertices (a simplicial map), so the complex after n splits is the full complex with
// every vertex born after split n replaced by its ancestor among vertices 0..n. No star
// is rebuilt: the cost is one pass over the full complex's rows, where a replay spends
// about a microsecond per split on stars (PSC.lod once the full complex is known).
#pragma once

#include <cstdint>
#include <vector>

#include "splits.hpp"

namespace armesh {

struct LevelOfDetail {
    std::vector<Vec3> vertices;                // as a replay computes them
    std::vector<int64_t> edges, triangles;     // canonical rows, flat
};

// `full_edges` (`full_triangles`): rows of 2 (3) PSC vertex ids of the complex after all
// splits, in any order. Throws invalid_argument for a vsid that names a vertex not yet
// born or a row id outside the full complex.
LevelOfDetail lod_from_full(const SplitView& splits, int64_t n, const int64_t* full_edges,
                            int64_t n_edges, const int64_t* full_triangles, int64_t n_triangles);

}  // namespace armesh
