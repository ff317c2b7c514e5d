// One candidate pair in GSlim's heap, ordered as the Python reference orders its tuples
// (cost key, tie key, pair, where, cost, versions): a total order, so any binary heap
// pops the same sequence as heapq.
#pragma once

#include <cstdint>

namespace armesh {

enum TieBreak : int { SMALL_STAR = 0, SHORT_EDGE = 1, NO_TIE_KEY = 2 };

struct Entry {
    double key;          // -inf (a tie at zero), a cost bin, or the exact cost
    int64_t star_size;   // small-star only (0 otherwise)
    double length2;      // squared pair length (0 for NO_TIE_KEY)
    int32_t a, b;        // the pair as its candidate slot holds it
    int32_t where;       // 0: at a, 1: at b, 2: midpoint
    double cost;
    int32_t version_a, version_b;
};

// Lexicographic "x comes after y", for std::push_heap / pop_heap as a min-heap.
inline bool after(const Entry& x, const Entry& y) {
    if (x.key != y.key) return x.key > y.key;
    if (x.star_size != y.star_size) return x.star_size > y.star_size;
    if (x.length2 != y.length2) return x.length2 > y.length2;
    if (x.a != y.a) return x.a > y.a;
    if (x.b != y.b) return x.b > y.b;
    if (x.where != y.where) return x.where > y.where;
    if (x.cost != y.cost) return x.cost > y.cost;
    if (x.version_a != y.version_a) return x.version_a > y.version_a;
    return x.version_b > y.version_b;
}

struct EntryAfter {
    bool operator()(const Entry& x, const Entry& y) const { return after(x, y); }
};

}  // namespace armesh
