// GSlim's collapse loop: the state of one run, as geometry/gslim.py's GSlim class keeps
// it (that file documents the method); every step mirrors it so both give the same bits.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "arrays.hpp"
#include "pair_heap.hpp"
#include "quadrics.hpp"
#include "replay.hpp"

namespace armesh {

struct GSlimOptions {
    std::array<double, 3> penalties{0.0, 1.0, 1.0};
    double sharp_cos = 0.0;        // cos of the sharp dihedral angle
    double flip_min_cos = 0.2;
    double topology_penalty = 1.0;
    int tie_break = SMALL_STAR;
    double tie_tolerance = 0.0;    // absolute: costs at or below it tie at zero
    int cost_bins = 8;
};

using Tri = std::array<int32_t, 3>;  // sorted ascending

struct CandidateSlot {
    int32_t other, pair;  // the far vertex and the pair's id
};

// A candidate pair in its stored order, and where and at what cost it would collapse.
struct Pair {
    int32_t first, second;
    int32_t where;  // 0: at first, 1: at second, 2: midpoint
    double cost;
};

// One contraction and the labels of its reverse split (see gslim.Collapse).
struct CollapseRecord {
    int32_t s, t;
    bool midpoint;
    uint8_t vertex_label;
    Vec3 position, offset;
    double cost;
    int64_t edges_begin, triangles_begin;  // into the flat label lists
};

// The splits of a PSC as flat arrays.
struct SplitArrays {
    Vec3 root{};
    std::vector<int64_t> vsid;
    std::vector<uint8_t> midpoint;
    std::vector<double> offset;         // 3 per split
    std::vector<uint8_t> topo;          // every split's labels, one after the other
    std::vector<int64_t> topo_offsets;  // split i: topo[offsets[i] .. offsets[i + 1]]
};

class GSlimRun {
public:
    GSlimRun(const ComplexView& sc, const GSlimOptions& options);

    // Collapse until `stop_at` vertices remain or `max_collapses` are done; returns false
    // when the heap ran dry first (the caller adds pairs, see add_pairs, and goes on).
    bool run(int64_t stop_at, int64_t max_collapses);
    // Make each (a, b) a candidate unless it already is one (rows are sorted first).
    void add_pairs(const int64_t* pairs, int64_t count);

    int64_t n_input() const { return static_cast<int64_t>(geo_.size()); }
    int64_t n_alive() const { return n_alive_; }
    bool heap_empty() const { return heap_.empty(); }
    int32_t root(int32_t v);
    const std::vector<CollapseRecord>& collapses() const { return collapses_; }
    const std::vector<int32_t>& edge_label_far() const { return edge_far_; }
    const std::vector<uint8_t>& edge_label_values() const { return edge_labels_; }
    const std::vector<std::array<int32_t, 2>>& triangle_label_far() const { return tri_far_; }
    const std::vector<uint8_t>& triangle_label_values() const { return tri_labels_; }
    const Vec3& position(int32_t v) const { return geo_[v].pos; }
    bool alive(int32_t v) const { return alive_[v] != 0; }

    // The current complex in input ids: edges (a < b) and sorted triangles, unordered.
    void current_simplices(std::vector<std::array<int64_t, 2>>& edges,
                           std::vector<std::array<int64_t, 3>>& triangles) const;
    std::vector<int64_t> psc_vertex_ids() const;  // needs n_alive() == 1
    SplitArrays to_splits() const;

private:
    // Cost the pair (GSlim._entry) and move it in the heap.
    void update(int32_t pair, bool infinite_cost);
    int32_t new_pair(int32_t first, int32_t second);
    void free_pair(int32_t pair);
    bool flips(int32_t s, int32_t t, const Vec3& p) const;
    void collapse(int32_t s, int32_t t, bool midpoint, const Vec3& p, double cost);
    void record_labels(int32_t s, int32_t t);
    void move_topology(int32_t s, int32_t t);
    void move_candidates(int32_t s, int32_t t);
    void add_candidate(int32_t a, int32_t b);

    GSlimOptions options_;
    // a vertex's position and quadric side by side, two cache lines: costing a pair reads
    // both of each end, and two separate arrays made that three or four misses per end
    struct alignas(64) Geometry {
        Vec3 pos;
        Quadric quad;
    };
    std::vector<Geometry> geo_;
    std::vector<std::vector<int32_t>> nbr_;
    std::vector<std::vector<Tri>> tris_;
    std::vector<uint8_t> alive_;
    std::vector<int32_t> version_, parent_;
    std::vector<std::vector<CandidateSlot>> cand_;
    std::vector<Pair> pairs_;
    std::vector<int32_t> free_pairs_;
    PairHeap heap_;
    int64_t n_alive_ = 0;
    std::vector<CollapseRecord> collapses_;
    std::vector<int32_t> edge_far_;
    std::vector<uint8_t> edge_labels_;
    std::vector<std::array<int32_t, 2>> tri_far_;
    std::vector<uint8_t> tri_labels_;
};

}  // namespace armesh
