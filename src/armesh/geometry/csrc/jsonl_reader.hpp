// A fast reader for the split lines of a .psc.jsonl file in exactly the form psc.save
// writes them (geometry/psc.py: _read_jsonl is the reference and keeps every other form).
#pragma once

#include <cstdint>
#include <string_view>
#include <vector>

namespace armesh {

struct SplitColumns {
    std::vector<int64_t> vsid;
    std::vector<uint8_t> midpoint;
    std::vector<double> offset;  // 3 per split
    std::vector<uint8_t> topo;
    std::vector<int64_t> topo_offsets{0};
};

// True with `out` filled when every non-blank line of `text` (the file after its header
// line) is {"vsid":N,"midpoint":B,"offset":[X,Y,Z],"topo":[L,...]} with no spaces, plain
// JSON numbers, labels 0..255 and finite offsets; false on anything else, for the
// reference to read or to word its error. The values are those json.loads gives.
bool read_split_lines_fast(std::string_view text, SplitColumns& out);

}  // namespace armesh
