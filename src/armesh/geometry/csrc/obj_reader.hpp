// A fast reader for the common OBJ file (geometry/io.py's _read_obj_reference is the
// reference): `v`, `f`, `l` and `p` lines of plain ASCII numbers; every other line is
// skipped as the reference skips it.
#pragma once

#include <cstdint>
#include <string_view>
#include <vector>

namespace armesh {

struct ObjArrays {
    std::vector<double> vertices;    // 3 per vertex
    std::vector<int64_t> edges;      // 2 per edge, 0-based; points as (i, i)
    std::vector<int64_t> triangles;  // 3 per triangle, polygons fanned from corner 0
};

// True with `out` filled when the whole file lies in the grammar this reader knows and
// holds no error. False on anything else (an error, a non-ASCII byte, a number Python
// reads but this reader does not, such as "1_0" or "nan"): the caller then runs the
// reference, which reads it or words its error; so the two never differ in what they
// accept, and the reference alone words the errors.
bool read_obj_fast(std::string_view text, ObjArrays& out);

}  // namespace armesh
