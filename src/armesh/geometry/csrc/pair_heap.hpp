// GSlim's priority queue: one item per candidate pair, updated in place.
//
// The Python reference pushes a fresh tuple (cost key, tie key, a, b, ...) whenever a
// pair's cost changes and skips stale tuples when it pops them. At any moment each
// candidate pair has exactly one valid tuple, the one of its latest push, and tuples of
// different pairs differ in (a, b); so the valid tuples come out in the order of
// (cost key, tie key, a, b) alone. This heap keeps just those, keyed the same way: the
// same sequence, with no stale entries to pop and a size bounded by the pairs.
#pragma once

#include <cstdint>
#include <vector>

namespace armesh {

enum TieBreak : int { SMALL_STAR = 0, SHORT_EDGE = 1, NO_TIE_KEY = 2 };

struct PairKey {
    double key;        // -inf (a tie at zero), a cost bin, or the exact cost
    double length2;    // squared pair length (0 without a tie key)
    int32_t star_size; // small-star only (0 otherwise)
    int32_t a, b;      // the pair in its stored order

    bool operator<(const PairKey& o) const {
        if (key != o.key) return key < o.key;
        if (star_size != o.star_size) return star_size < o.star_size;
        if (length2 != o.length2) return length2 < o.length2;
        if (a != o.a) return a < o.a;
        return b < o.b;
    }
};

class PairHeap {
public:
    bool empty() const { return items_.empty(); }
    size_t size() const { return items_.size(); }
    int32_t top() const { return items_[0].pair; }

    // Insert `pair` or move it to its new key.
    void set(int32_t pair, const PairKey& key) {
        if (static_cast<size_t>(pair) >= slot_.size()) slot_.resize(pair + 1, -1);
        int64_t i = slot_[pair];
        if (i < 0) {
            i = static_cast<int64_t>(items_.size());
            items_.push_back({key, pair});
            slot_[pair] = i;
            up(i);
            return;
        }
        const bool smaller = key < items_[i].key;
        items_[i].key = key;
        if (smaller) up(i); else down(i);
    }

    void remove(int32_t pair) {
        if (static_cast<size_t>(pair) >= slot_.size() || slot_[pair] < 0) return;
        const int64_t i = slot_[pair];
        slot_[pair] = -1;
        const int64_t last = static_cast<int64_t>(items_.size()) - 1;
        if (i != last) {
            const int32_t moved = items_[last].pair;
            place(i, items_[last]);
            items_.pop_back();
            up(i);
            down(slot_[moved]);
        } else {
            items_.pop_back();
        }
    }

    void pop() { remove(items_[0].pair); }

private:
    static constexpr int64_t ARITY = 4;  // shallower than binary: fewer cache misses per sift

    struct Item {
        PairKey key;
        int32_t pair;
    };

    void place(int64_t i, const Item& item) {
        items_[i] = item;
        slot_[item.pair] = i;
    }

    void up(int64_t i) {
        const Item item = items_[i];
        while (i > 0) {
            const int64_t parent = (i - 1) / ARITY;
            if (!(item.key < items_[parent].key)) break;
            place(i, items_[parent]);
            i = parent;
        }
        place(i, item);
    }

    void down(int64_t i) {
        const int64_t n = static_cast<int64_t>(items_.size());
        const Item item = items_[i];
        while (true) {
            const int64_t first = ARITY * i + 1;
            if (first >= n) break;
            int64_t child = first;
            const int64_t end = first + ARITY < n ? first + ARITY : n;
            for (int64_t c = first + 1; c < end; ++c)
                if (items_[c].key < items_[child].key) child = c;
            if (!(items_[child].key < item.key)) break;
            place(i, items_[child]);
            i = child;
        }
        place(i, item);
    }

    std::vector<Item> items_;
    std::vector<int64_t> slot_;  // pair -> index in items_, -1 when absent
};

}  // namespace armesh
