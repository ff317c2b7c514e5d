// A PSC's splits as flat arrays (see psc.SplitArrays), and replaying them.
#pragma once

#include <cstdint>
#include <functional>

#include "replay.hpp"

namespace armesh {

struct SplitView {
    Vec3 root{};
    const int64_t* vsid = nullptr;
    const uint8_t* midpoint = nullptr;
    const double* offset = nullptr;        // 3 per split
    const uint8_t* topo = nullptr;
    const int64_t* topo_offsets = nullptr;  // n_splits + 1 entries
    int64_t n_splits = 0;
};

// Check the arrays' own consistency (offsets, finite values); throws invalid_argument.
void check_split_view(const SplitView& splits);

// Apply the first n splits to `state` (a fresh Replay of the root), checking every
// record when `check`; a bad one throws invalid_argument "split i: ..." worded as
// psc.Replay words it. `after` (if set) runs after each split with its index and star.
void replay_splits(const SplitView& splits, int64_t n, Replay& state, bool check,
                   const std::function<void(int64_t, const Star&)>& after = {});

}  // namespace armesh
