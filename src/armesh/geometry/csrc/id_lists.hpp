// Short lists of simplex ids, one per vertex, kept in one pool: a replay appends to and
// rewrites tens of thousands of them, and one heap block per list (std::vector each)
// spent its time in malloc, free and cache misses between scattered blocks.
#pragma once

#include <algorithm>
#include <cstdint>
#include <limits>
#include <vector>

#include "arrays.hpp"
#include "prefetch.hpp"

namespace armesh {

class IdLists {
public:
    // Ids are stored as int32 (half the memory traffic); larger ids are refused.
    static constexpr int64_t max_id = std::numeric_limits<int32_t>::max();

    int64_t n_lists() const { return static_cast<int64_t>(slots_.size()); }

    // Room for `n_lists` lists and `n_ids` ids in all (a hint: growing past it is fine).
    void reserve(int64_t n_lists, int64_t n_ids) {
        slots_.reserve(static_cast<size_t>(n_lists));
        pool_.reserve(static_cast<size_t>(n_ids));
    }

    // A new empty list with room for `capacity` ids before it moves.
    void add_list(uint32_t capacity) {
        capacity = std::max<uint32_t>(capacity, 4);
        slots_.push_back({static_cast<int64_t>(pool_.size()), 0, capacity});
        pool_.resize(pool_.size() + capacity);
    }

    const int32_t* begin(int64_t list) const { return pool_.data() + slots_[list].begin; }
    const int32_t* end(int64_t list) const { return begin(list) + slots_[list].size; }
    uint32_t size(int64_t list) const { return slots_[list].size; }

    void clear(int64_t list) { slots_[list].size = 0; }

    // Hints for a replay that knows which lists it reads next (prefetch.hpp).
    void prefetch_slot(int64_t list) const { prefetch(&slots_[list]); }
    void prefetch_ids(int64_t list) const {
        prefetch(begin(list));
        if (size(list) > 8) prefetch(end(list) - 1);  // a list may straddle two lines
    }

    // Append `id`; the callers keep every list ascending by appending only ids larger
    // than those already in it.
    void push_back(int64_t list, int64_t id) {
        if (id > max_id) fail("the complex is too large for the core (over 2^31 simplices)");
        Slot& slot = slots_[list];
        if (slot.size == slot.capacity) grow(list);
        pool_[slots_[list].begin + slots_[list].size++] = static_cast<int32_t>(id);
    }

private:
    struct Slot {
        int64_t begin;
        uint32_t size, capacity;
    };

    // A full list moves to the end of the pool with twice the room; its old block stays
    // unused (the pool holds at most about twice the live ids).
    void grow(int64_t list) {
        const Slot old = slots_[list];
        const uint32_t capacity = 2 * old.capacity;
        const int64_t begin = static_cast<int64_t>(pool_.size());
        pool_.resize(pool_.size() + capacity);
        std::copy(pool_.begin() + old.begin, pool_.begin() + old.begin + old.size,
                  pool_.begin() + begin);
        slots_[list] = {begin, old.size, capacity};
    }

    std::vector<Slot> slots_;
    std::vector<int32_t> pool_;
};

}  // namespace armesh
