// A PSC's split lines as psc.save writes them (geometry/psc.py: _jsonl_lines), made in
// C++: formatting 100k floats the Python way took most of `armesh encode`'s writing.
#pragma once

#include <string>

#include "splits.hpp"

namespace armesh {

// Append `x` (finite) as Python's repr(float) writes it: the shortest digits that read
// back as x, in positional form for exponents -4..15 (with ".0" when whole) and as
// d.ddde+XX otherwise.
void append_python_repr(std::string& out, double x);

// Every split's line, '\n'-terminated: {"vsid":..,"midpoint":..,"offset":[..],"topo":[..]}.
std::string jsonl_split_lines(const SplitView& splits);

}  // namespace armesh
