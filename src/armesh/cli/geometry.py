"""Geometry commands: encode, lod, simplify, info, demo."""

from __future__ import annotations

import json
from pathlib import Path

from armesh.cli.common import (CLIError, add_gslim_options, add_mesh_options, add_target,
                               check_target, encode_file, folder_option, gslim_settings,
                               level_of_detail, load_mesh)


def cmd_encode(args):
    sc, psc = encode_file(args.mesh, args)
    psc.save(args.output)
    print(f"{args.mesh}: {sc.n_vertices} vertices -> {len(psc.splits)} splits -> {args.output}")


def cmd_lod(args):
    from armesh.geometry.io import save
    from armesh.geometry.psc import PSC

    check_target(args)
    sc = level_of_detail(PSC.load(args.psc), args)
    save(args.output, sc)
    print(f"{args.psc}: LOD with {sc.n_vertices} vertices, {sc.n_edges} edges, "
          f"{sc.n_triangles} triangles -> {args.output}")


def cmd_simplify(args):
    from armesh.geometry.gslim import simplify_to
    from armesh.geometry.io import save

    check_target(args)
    sc, _ = load_mesh(args.mesh, args)
    target = (args.vertices if args.vertices is not None
              else max(1, round(args.ratio * sc.n_vertices)))
    if not 1 <= target <= sc.n_vertices:
        raise CLIError(f"--vertices must lie in [1, {sc.n_vertices}], got {target}")
    out = simplify_to(sc, target, gslim_settings(args), progress=not args.quiet)
    save(args.output, out)
    print(f"{args.mesh}: {sc.n_vertices} -> {out.n_vertices} vertices, {out.n_triangles} "
          f"triangles -> {args.output}")


def cmd_info(args):
    from armesh.geometry.psc import PSC, is_psc_path

    path = Path(args.path)
    if is_psc_path(path):
        psc = PSC.load(path)
        sc = psc.lod()
        info = {"path": str(path), "splits": len(psc.splits), **sc.summary(),
                "raw_tokens_per_vertex": psc.raw_tokens_per_vertex()}
    else:
        sc, report = load_mesh(path, args)
        info = {"path": str(path), **sc.summary(),
                "unreferenced_vertices_dropped": report.unreferenced_vertices,
                "duplicate_vertices_merged": report.merged_vertices,
                "degenerate_triangles_dropped": report.degenerate_triangles,
                "duplicate_triangles_dropped": report.duplicate_triangles}
    if args.json:
        print(json.dumps(info))
    else:
        width = max(map(len, info))
        for key, value in info.items():
            shown = f"{value:.2f}" if isinstance(value, float) else value
            print(f"{key.replace('_', ' '):<{width}}  {shown}")


def cmd_demo(args):
    from armesh.geometry.examples import write_chair_demo

    folder_option(args.output, "-o", "the demo writes")
    for line in write_chair_demo(args.output, gslim_settings(args), progress=not args.quiet):
        print(line)
    print(f"wrote {args.output}/chair.psc.jsonl and the LOD series chair_lod_*.obj")


def add_parsers(sub) -> None:
    p = sub.add_parser("encode", help="mesh -> progressive simplicial complex (.psc.jsonl)")
    p.add_argument("mesh")
    p.add_argument("-o", "--output", required=True)
    add_mesh_options(p)
    add_gslim_options(p)
    p.set_defaults(func=cmd_encode)

    p = sub.add_parser("lod", help="PSC -> mesh at a level of detail")
    p.add_argument("psc")
    p.add_argument("-o", "--output", required=True)
    add_target(p)
    p.set_defaults(func=cmd_lod)

    p = sub.add_parser("simplify", help="mesh -> GSlim-simplified mesh")
    p.add_argument("mesh")
    p.add_argument("-o", "--output", required=True)
    add_target(p)
    add_mesh_options(p)
    add_gslim_options(p)
    p.set_defaults(func=cmd_simplify)

    p = sub.add_parser("info", help="statistics of a mesh or PSC file")
    p.add_argument("path")
    p.add_argument("--json", action="store_true")
    add_mesh_options(p)
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("demo", help="encode the built-in chair and write its LOD series")
    p.add_argument("-o", "--output", default="demo_out")
    add_gslim_options(p)
    p.set_defaults(func=cmd_demo)
