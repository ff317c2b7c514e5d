// A hint to the CPU to fetch a cache line that is read soon: PSC replay waits on cache
// misses along vsid -> list slot -> list -> simplices, and the splits' vsids are known
// in advance, so those waits can overlap with the work of the splits before.
#pragma once

namespace armesh {

inline void prefetch(const void* address) {
#if defined(__GNUC__) || defined(__clang__)
    __builtin_prefetch(address);
#else
    (void)address;
#endif
}

}  // namespace armesh
