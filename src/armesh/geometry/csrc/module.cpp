// Python bindings of the geometric core (armesh.geometry._gslim_core). Arrays come in
// as NumPy arrays of the exact dtype and shape (no silent conversion: a wrong one is a
// TypeError) and go out as NumPy arrays that own their memory.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <limits>
#include <vector>

#include "components.hpp"
#include "gslim.hpp"
#include "jsonl.hpp"
#include "jsonl_reader.hpp"
#include "lod.hpp"
#include "obj_reader.hpp"
#include "quadrics.hpp"
#include "splits.hpp"
#include "timeline.hpp"

namespace nb = nanobind;
using namespace armesh;

namespace {

using Vertices = nb::ndarray<const double, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using Edges = nb::ndarray<const int64_t, nb::shape<-1, 2>, nb::c_contig, nb::device::cpu>;
using Triangles = nb::ndarray<const int64_t, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;

template <class T>
using Array = nb::ndarray<nb::numpy, T>;

// A NumPy array that takes over `values` (shape: the leading dimension is inferred).
template <class T>
Array<T> to_numpy(std::vector<T>&& values, size_t width = 0) {
    auto* owned = new std::vector<T>(std::move(values));
    nb::capsule owner(owned, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
    if (width == 0) {
        const size_t shape[1] = {owned->size()};
        return Array<T>(owned->data(), 1, shape, owner);
    }
    const size_t shape[2] = {owned->size() / width, width};
    return Array<T>(owned->data(), 2, shape, owner);
}

template <class T, size_t W>
Array<T> rows_to_numpy(const std::vector<std::array<T, W>>& rows) {
    std::vector<T> flat;
    flat.reserve(rows.size() * W);
    for (const auto& r : rows) flat.insert(flat.end(), r.begin(), r.end());
    return to_numpy(std::move(flat), W);
}

ComplexView view(const Vertices& v, const Edges& e, const Triangles& t) {
    ComplexView sc;
    sc.vertices = v.data();
    sc.n = static_cast<int64_t>(v.shape(0));
    sc.edges = e.data();
    sc.n_edges = static_cast<int64_t>(e.shape(0));
    sc.triangles = t.data();
    sc.n_triangles = static_cast<int64_t>(t.shape(0));
    return sc;
}

// The checked complex and its edge-triangle incidences (the setup both functions share).
struct Incidence {
    ComplexView sc;
    EdgeIndex index;
    EdgeTriangles et;
    Incidence(const Vertices& v, const Edges& e, const Triangles& t)
        : sc(checked(view(v, e, t))), index(sc), et(edge_triangles(sc, index)) {}
    static ComplexView checked(ComplexView sc) {
        check_finite(sc.vertices, 3 * sc.n, "vertices");
        check_canonical_rows(sc.edges, sc.n_edges, 2, sc.n, "edge");
        check_canonical_rows(sc.triangles, sc.n_triangles, 3, sc.n, "triangle");
        return sc;
    }
};

Array<double> py_edge_penalty_weights(const Vertices& v, const Edges& e, const Triangles& t,
                                      double sharp_cos) {
    const Incidence inc(v, e, t);
    return to_numpy(edge_penalty_weights(inc.sc, inc.et, sharp_cos));
}

Array<double> py_vertex_quadrics(const Vertices& v, const Edges& e, const Triangles& t,
                                 std::array<double, 3> penalties, double sharp_cos) {
    const Incidence inc(v, e, t);
    const auto q = vertex_quadrics(inc.sc, edge_penalty_weights(inc.sc, inc.et, sharp_cos), penalties);
    std::vector<double> flat;
    flat.reserve(q.size() * 10);
    for (const auto& row : q) flat.insert(flat.end(), row.begin(), row.end());
    return to_numpy(std::move(flat), 10);
}

GSlimOptions make_options(std::array<double, 3> penalties, double sharp_cos, double flip_min_cos,
                          double topology_penalty, int tie_break, double tie_tolerance,
                          int cost_bins) {
    require(tie_break >= SMALL_STAR && tie_break <= NO_TIE_KEY, "tie_break must be 0, 1 or 2");
    require(cost_bins >= 0, "cost_bins must be >= 0");
    return GSlimOptions{penalties, sharp_cos, flip_min_cos, topology_penalty, tie_break,
                        tie_tolerance, cost_bins};
}

nb::dict collapse_records(const GSlimRun& run) {
    const auto& cols = run.collapses();
    std::vector<int64_t> s, t, edge_offsets, tri_offsets;
    std::vector<uint8_t> midpoint, vertex_label;
    std::vector<double> position, offset, cost;
    for (const auto& c : cols) {
        s.push_back(c.s);
        t.push_back(c.t);
        midpoint.push_back(c.midpoint);
        vertex_label.push_back(c.vertex_label);
        position.insert(position.end(), c.position.begin(), c.position.end());
        offset.insert(offset.end(), c.offset.begin(), c.offset.end());
        cost.push_back(c.cost);
        edge_offsets.push_back(c.edges_begin);
        tri_offsets.push_back(c.triangles_begin);
    }
    edge_offsets.push_back(static_cast<int64_t>(run.edge_label_far().size()));
    tri_offsets.push_back(static_cast<int64_t>(run.triangle_label_far().size()));
    std::vector<int64_t> edge_far(run.edge_label_far().begin(), run.edge_label_far().end());
    std::vector<int64_t> tri_far;
    for (const auto& p : run.triangle_label_far()) tri_far.insert(tri_far.end(), p.begin(), p.end());
    nb::dict out;
    out["s"] = to_numpy(std::move(s));
    out["t"] = to_numpy(std::move(t));
    out["midpoint"] = to_numpy(std::move(midpoint));
    out["vertex_label"] = to_numpy(std::move(vertex_label));
    out["position"] = to_numpy(std::move(position), 3);
    out["offset"] = to_numpy(std::move(offset), 3);
    out["cost"] = to_numpy(std::move(cost));
    out["edge_offsets"] = to_numpy(std::move(edge_offsets));
    out["edge_far"] = to_numpy(std::move(edge_far));
    out["edge_labels"] = to_numpy(std::vector<uint8_t>(run.edge_label_values()));
    out["triangle_offsets"] = to_numpy(std::move(tri_offsets));
    out["triangle_far"] = to_numpy(std::move(tri_far), 2);
    out["triangle_labels"] = to_numpy(std::vector<uint8_t>(run.triangle_label_values()));
    return out;
}

nb::tuple splits_to_python(SplitArrays&& sp) {
    return nb::make_tuple(sp.root, to_numpy(std::move(sp.vsid)), to_numpy(std::move(sp.midpoint)),
                          to_numpy(std::move(sp.offset), 3), to_numpy(std::move(sp.topo)),
                          to_numpy(std::move(sp.topo_offsets)));
}

template <class T>
using Column = nb::ndarray<const T, nb::shape<-1>, nb::c_contig, nb::device::cpu>;
using Offsets = nb::ndarray<const double, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;

SplitView split_view(std::array<double, 3> root, const Column<int64_t>& vsid,
                     const Column<uint8_t>& midpoint, const Offsets& offset,
                     const Column<uint8_t>& topo, const Column<int64_t>& topo_offsets) {
    const size_t k = vsid.shape(0);
    require(midpoint.shape(0) == k && offset.shape(0) == k && topo_offsets.shape(0) == k + 1,
            "split arrays disagree in length (vsid, midpoint, offset: k; topo_offsets: k + 1)");
    SplitView sp{root, vsid.data(), midpoint.data(), offset.data(), topo.data(),
                 topo_offsets.data(), static_cast<int64_t>(k)};
    for (size_t i = 0; i <= k; ++i) {
        const int64_t o = sp.topo_offsets[i];
        if (o < 0 || o > static_cast<int64_t>(topo.shape(0)))
            fail("topo_offsets[" + std::to_string(i) + "] lies outside topo");
    }
    check_split_view(sp);
    return sp;
}

nb::tuple py_replay(std::array<double, 3> root, const Column<int64_t>& vsid,
                    const Column<uint8_t>& midpoint, const Offsets& offset,
                    const Column<uint8_t>& topo, const Column<int64_t>& topo_offsets,
                    int64_t n_splits, bool check) {
    const SplitView sp = split_view(root, vsid, midpoint, offset, topo, topo_offsets);
    require(0 <= n_splits && n_splits <= sp.n_splits, "n_splits out of range");
    Replay state(sp.root);
    replay_splits(sp, n_splits, state, check);
    return nb::make_tuple(rows_to_numpy(state.positions()), to_numpy(state.canonical_edges(), 2),
                          to_numpy(state.canonical_triangles(), 3));
}

nb::tuple py_lod_from_full(std::array<double, 3> root, const Column<int64_t>& vsid,
                           const Column<uint8_t>& midpoint, const Offsets& offset,
                           const Column<uint8_t>& topo, const Column<int64_t>& topo_offsets,
                           int64_t n_splits, const Edges& full_edges,
                           const Triangles& full_triangles) {
    const SplitView sp = split_view(root, vsid, midpoint, offset, topo, topo_offsets);
    LevelOfDetail lod = lod_from_full(sp, n_splits, full_edges.data(),
                                      static_cast<int64_t>(full_edges.shape(0)),
                                      full_triangles.data(),
                                      static_cast<int64_t>(full_triangles.shape(0)));
    return nb::make_tuple(rows_to_numpy(lod.vertices), to_numpy(std::move(lod.edges), 2),
                          to_numpy(std::move(lod.triangles), 3));
}

nb::tuple py_level_sizes(std::array<double, 3> root, const Column<int64_t>& vsid,
                         const Column<uint8_t>& midpoint, const Offsets& offset,
                         const Column<uint8_t>& topo, const Column<int64_t>& topo_offsets) {
    const SplitView sp = split_view(root, vsid, midpoint, offset, topo, topo_offsets);
    Replay state(sp.root);
    std::vector<int64_t> n_edges{0}, n_triangles{0};
    replay_splits(sp, sp.n_splits, state, true, [&](int64_t, const Star&) {
        n_edges.push_back(static_cast<int64_t>(state.edges().size()));
        n_triangles.push_back(static_cast<int64_t>(state.triangles().size()));
    });
    return nb::make_tuple(to_numpy(std::move(n_edges)), to_numpy(std::move(n_triangles)));
}

nb::str py_jsonl_lines(std::array<double, 3> root, const Column<int64_t>& vsid,
                       const Column<uint8_t>& midpoint, const Offsets& offset,
                       const Column<uint8_t>& topo, const Column<int64_t>& topo_offsets) {
    const std::string text =
        jsonl_split_lines(split_view(root, vsid, midpoint, offset, topo, topo_offsets));
    return nb::str(text.data(), text.size());
}

// (vsid, midpoint, offset, topo, topo_offsets) of a .psc.jsonl file's split lines (the
// text after its header), or None where the fast reader does not apply (psc._read_jsonl
// then parses them in Python, which words any error).
nb::object py_read_split_lines(const nb::bytes& data) {
    SplitColumns c;
    if (!read_split_lines_fast(std::string_view(data.c_str(), data.size()), c)) return nb::none();
    return nb::make_tuple(to_numpy(std::move(c.vsid)), to_numpy(std::move(c.midpoint)),
                          to_numpy(std::move(c.offset), 3), to_numpy(std::move(c.topo)),
                          to_numpy(std::move(c.topo_offsets)));
}

template <size_t W>
void put_occurrences(nb::dict& out, const char* name, const char* prefix, Occurrences<W>&& occ,
                     int64_t n_levels) {
    for (auto& d : occ.death)
        if (d < 0) d = n_levels;
    out[name] = rows_to_numpy(occ.vertices);
    out[(std::string(prefix) + "_birth").c_str()] = to_numpy(std::move(occ.birth));
    out[(std::string(prefix) + "_death").c_str()] = to_numpy(std::move(occ.death));
}

nb::dict py_timeline(std::array<double, 3> root, const Column<int64_t>& vsid,
                     const Column<uint8_t>& midpoint, const Offsets& offset,
                     const Column<uint8_t>& topo, const Column<int64_t>& topo_offsets) {
    const SplitView sp = split_view(root, vsid, midpoint, offset, topo, topo_offsets);
    Timeline tl = make_timeline(sp);
    const int64_t n_levels = sp.n_splits + 1;
    nb::dict out;
    put_occurrences(out, "triangles", "triangle", std::move(tl.triangles), n_levels);
    put_occurrences(out, "edges", "edge", std::move(tl.edges), n_levels);
    out["position_level"] = to_numpy(std::move(tl.move_level));
    out["position_vertex"] = to_numpy(std::move(tl.move_vertex));
    out["positions"] = to_numpy(std::move(tl.move_position), 3);
    out["n_edges"] = to_numpy(std::move(tl.n_edges));
    out["n_triangles"] = to_numpy(std::move(tl.n_triangles));
    return out;
}

// (vertices, edges, triangles) of an OBJ file's bytes, or None where the fast reader
// does not apply (geometry/io.py then runs the reference reader, which words any error).
nb::object py_read_obj(const nb::bytes& data) {
    ObjArrays arrays;
    if (!read_obj_fast(std::string_view(data.c_str(), data.size()), arrays)) return nb::none();
    return nb::make_tuple(to_numpy(std::move(arrays.vertices), 3),
                          to_numpy(std::move(arrays.edges), 2),
                          to_numpy(std::move(arrays.triangles), 3));
}

}  // namespace

NB_MODULE(_gslim_core, m) {
    m.doc() = "armesh's compiled geometric core: GSlim and PSC replay (see geometry/gslim.py)";
    m.def("edge_penalty_weights", &py_edge_penalty_weights, nb::arg("vertices").noconvert(),
          nb::arg("edges").noconvert(), nb::arg("triangles").noconvert(), nb::arg("sharp_cos"));
    m.def("vertex_quadrics", &py_vertex_quadrics, nb::arg("vertices").noconvert(),
          nb::arg("edges").noconvert(), nb::arg("triangles").noconvert(), nb::arg("penalties"),
          nb::arg("sharp_cos"));

    m.def("read_obj", &py_read_obj, nb::arg("data"),
          "(vertices, edges, triangles) of an OBJ file's bytes as io._read_obj_reference "
          "reads them, or None (an error, or a form only the reference reads).");

    m.def("component_labels",
          [](int64_t n, const Edges& edges) {
              require(n >= 0, "n must be >= 0");
              return to_numpy(component_labels(n, edges.data(), static_cast<int64_t>(edges.shape(0))));
          },
          nb::arg("n"), nb::arg("edges").noconvert(),
          "Component label per vertex, numbered as scipy's connected_components numbers them.");

    m.def("replay", &py_replay, nb::arg("root"), nb::arg("vsid").noconvert(),
          nb::arg("midpoint").noconvert(), nb::arg("offset").noconvert(),
          nb::arg("topo").noconvert(), nb::arg("topo_offsets").noconvert(), nb::arg("n_splits"),
          nb::arg("check"),
          "(vertices, canonical edges, canonical triangles) after the first n_splits splits.");
    m.def("lod_from_full", &py_lod_from_full, nb::arg("root"), nb::arg("vsid").noconvert(),
          nb::arg("midpoint").noconvert(), nb::arg("offset").noconvert(),
          nb::arg("topo").noconvert(), nb::arg("topo_offsets").noconvert(), nb::arg("n_splits"),
          nb::arg("full_edges").noconvert(), nb::arg("full_triangles").noconvert(),
          "replay's result after n_splits splits, as the image of the complex after all of "
          "them (rows of PSC ids in any order): the splits' labels are not read.");
    m.def("level_sizes", &py_level_sizes, nb::arg("root"), nb::arg("vsid").noconvert(),
          nb::arg("midpoint").noconvert(), nb::arg("offset").noconvert(),
          nb::arg("topo").noconvert(), nb::arg("topo_offsets").noconvert(),
          "(edge count, triangle count) at every level, the root first.");
    m.def("jsonl_lines", &py_jsonl_lines, nb::arg("root"), nb::arg("vsid").noconvert(),
          nb::arg("midpoint").noconvert(), nb::arg("offset").noconvert(),
          nb::arg("topo").noconvert(), nb::arg("topo_offsets").noconvert(),
          "The split lines of a .psc.jsonl file, as psc._jsonl_lines writes them, joined.");
    m.def("read_split_lines", &py_read_split_lines, nb::arg("data"),
          "The split arrays of a .psc.jsonl file's lines after the header, or None.");
    m.def("timeline", &py_timeline, nb::arg("root"), nb::arg("vsid").noconvert(),
          nb::arg("midpoint").noconvert(), nb::arg("offset").noconvert(),
          nb::arg("topo").noconvert(), nb::arg("topo_offsets").noconvert(),
          "The viewer's occurrences and moves (see eval/viewer.py: timeline).");

    nb::class_<GSlimRun>(m, "GSlimRun")
        .def("__init__",
             [](GSlimRun* self, const Vertices& v, const Edges& e, const Triangles& t,
                std::array<double, 3> penalties, double sharp_cos, double flip_min_cos,
                double topology_penalty, int tie_break, double tie_tolerance, int cost_bins) {
                 new (self) GSlimRun(view(v, e, t),
                                     make_options(penalties, sharp_cos, flip_min_cos,
                                                  topology_penalty, tie_break, tie_tolerance,
                                                  cost_bins));
             },
             nb::arg("vertices").noconvert(), nb::arg("edges").noconvert(),
             nb::arg("triangles").noconvert(), nb::arg("penalties"), nb::arg("sharp_cos"),
             nb::arg("flip_min_cos"), nb::arg("topology_penalty"), nb::arg("tie_break"),
             nb::arg("tie_tolerance"), nb::arg("cost_bins"))
        .def("run", &GSlimRun::run, nb::arg("stop_at"),
             nb::arg("max_collapses") = std::numeric_limits<int64_t>::max(),
             "Collapse down to stop_at vertices; False when the heap ran dry first.")
        .def("add_pairs",
             [](GSlimRun& run, const Edges& pairs) {
                 run.add_pairs(pairs.data(), static_cast<int64_t>(pairs.shape(0)));
             },
             nb::arg("pairs").noconvert())
        .def_prop_ro("n_alive", &GSlimRun::n_alive)
        .def_prop_ro("n_input", &GSlimRun::n_input)
        .def_prop_ro("heap_empty", &GSlimRun::heap_empty)
        .def("alive_ids",
             [](const GSlimRun& run) {
                 std::vector<int64_t> ids;
                 for (int64_t v = 0; v < run.n_input(); ++v)
                     if (run.alive(static_cast<int32_t>(v))) ids.push_back(v);
                 return to_numpy(std::move(ids));
             })
        .def("roots",
             [](GSlimRun& run, const nb::ndarray<const int64_t, nb::shape<-1>, nb::c_contig,
                                                 nb::device::cpu>& ids) {
                 std::vector<int64_t> out(ids.shape(0));
                 for (size_t i = 0; i < out.size(); ++i) {
                     const int64_t v = ids(i);
                     require(0 <= v && v < run.n_input(), "vertex id out of range");
                     out[i] = run.root(static_cast<int32_t>(v));
                 }
                 return to_numpy(std::move(out));
             },
             nb::arg("ids").noconvert(), "Component root of each vertex id.")
        .def("positions",
             [](const GSlimRun& run) {
                 std::vector<double> out;
                 out.reserve(3 * run.n_input());
                 for (int64_t v = 0; v < run.n_input(); ++v) {
                     const Vec3& p = run.position(static_cast<int32_t>(v));
                     out.insert(out.end(), p.begin(), p.end());
                 }
                 return to_numpy(std::move(out), 3);
             })
        .def("current_simplices",
             [](const GSlimRun& run) {
                 std::vector<std::array<int64_t, 2>> edges;
                 std::vector<std::array<int64_t, 3>> triangles;
                 run.current_simplices(edges, triangles);
                 return nb::make_tuple(rows_to_numpy(edges), rows_to_numpy(triangles));
             })
        .def("psc_vertex_ids",
             [](const GSlimRun& run) {
                 require(run.n_alive() == 1, "the run has not reached one vertex");
                 return to_numpy(run.psc_vertex_ids());
             })
        .def("to_splits",
             [](const GSlimRun& run) {
                 require(run.n_alive() == 1, "the run has not reached one vertex");
                 return splits_to_python(run.to_splits());
             },
             "(root, vsid, midpoint, offset, topo, topo_offsets) of the PSC.")
        .def("collapse_records", &collapse_records);
}
