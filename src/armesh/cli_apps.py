"""The application commands of `armesh`: refine, skeleton, edit and view.

Kept apart from `armesh.cli` (geometry and token commands) and `armesh.cli_model` (model
commands) so each file stays short; `armesh.cli.build_parser` adds these parsers and
reports their errors the same way.
"""

from __future__ import annotations

import json
from pathlib import Path

from .cli import CLIError


# ------------------------------------------------------------------ refine
def cmd_refine(args):
    import numpy as np
    from tqdm import tqdm

    from .gslim import GSlimSettings
    from .io import atomic_write, load, normalize_unit_cube, save
    from .refine import make_prompt, refine, to_frame
    from .sample import SampleSettings, load_checkpoint, resolve_category, token_budget
    from .viewer import write_viewer

    coarse, report = load(args.coarse)
    model, tokenizer, info = load_checkpoint(args.checkpoint, device=args.device)
    category, n_categories = resolve_category(args.category, info)
    penalties = info.get("penalties") or GSlimSettings().penalties  # as in training
    prompt = make_prompt(coarse, tokenizer, penalties, category)
    m = prompt.n_vertices
    if args.ratio is not None and args.ratio <= 1:
        raise CLIError(f"--ratio must be > 1 (a multiple of the input's {m} vertices)")
    target = round(args.ratio * m) if args.ratio is not None else args.max_vertices
    settings = SampleSettings(temperature=args.temperature, top_k=args.top_k, top_p=args.top_p,
                              max_tokens=args.max_tokens, max_vertices=target,
                              min_vertices=m + 1, seed=args.seed, batch_size=args.batch_size)
    budget = token_budget(model, settings)
    if len(prompt.ids) + 3 >= budget:
        raise CLIError(f"{args.coarse}: its {m} vertices take {len(prompt.ids)} tokens, the "
                       f"model's budget is {budget}: give a coarser input (armesh simplify "
                       f"--vertices N)")
    try:
        with tqdm(total=args.n, desc="refinements", unit="shape", disable=args.quiet) as bar:
            samples = refine(model, tokenizer, prompt, args.n, settings, category,
                             n_categories, pin=not args.move_input, device=args.device,
                             progress=bar)
    except ValueError as exc:
        raise CLIError(f"{args.coarse}: {exc}") from None
    center, scale = np.asarray(report.center), report.scale
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    user_coarse = to_frame(prompt.psc, center, scale).lod()
    save(out / "coarse.obj", user_coarse)
    frame = normalize_unit_cube(user_coarse.vertices)[1:]
    placed = coarse.vertices / scale + center  # where the user put the input's vertices
    summary, pictures = [], [] if args.no_render else [_render(user_coarse, frame)]
    for i, s in enumerate(samples):
        stem = out / f"refined_{i:03d}"
        psc = to_frame(s.psc, center, scale)
        psc.meta["refine"] = {"coarse": str(args.coarse), "checkpoint": str(args.checkpoint),
                              "prompt_vertices": m, "pinned": not args.move_input,
                              "seed": args.seed, "stop": s.stop}
        psc.save(f"{stem}.psc.jsonl")
        refined = psc.lod()
        save(f"{stem}.obj", refined)
        write_viewer(psc, f"{stem}.html", title=f"refined {i} of {Path(args.coarse).name}",
                     initial_vertices=m)
        moved = np.abs(refined.vertices[prompt.psc_ids] - placed)
        summary.append({"sample": i, "stop": s.stop, "tokens": len(s.ids),
                        "vertices": refined.n_vertices, "triangles": refined.n_triangles,
                        "viewer": f"{stem.name}.html",
                        "input_vertex_max_shift": float(moved.max() if moved.size else 0.0)})
        if not args.no_render:
            pictures.append(_render(refined, frame))
    if not args.no_render:
        from .render import contact_sheet, save_png

        save_png(out / "before_after.png", contact_sheet(
            pictures, columns=min(5, len(pictures)),
            labels=[f"input: {m} v"] + [f"{d['sample']}: {d['vertices']} v" for d in summary]))
    with atomic_write(out / "refine.json", "w") as f:
        json.dump({"coarse": str(args.coarse), "prompt_vertices": m,
                   "prompt_tokens": len(prompt.ids), "samples": summary}, f, indent=1)
    shift = max(d["input_vertex_max_shift"] for d in summary)
    print(f"{args.coarse}: {m} vertices -> {len(samples)} refinements "
          f"({min(d['vertices'] for d in summary)}-{max(d['vertices'] for d in summary)} "
          f"vertices) -> {out}; input vertices moved by at most {shift:.2e}")


def _render(sc, frame):
    from .render import render

    return render(sc, size=192, frame=frame)  # one frame: before and after line up


# ------------------------------------------------------------ skeleton, edit
def cmd_skeleton(args):
    from .cli import _settings
    from .skeleton import make_skeleton, save_skeleton, sidecar_path

    if not str(args.output).lower().endswith(".obj"):
        raise CLIError(f"{args.output}: the skeleton is written as OBJ (give a .obj name)")
    skeleton = make_skeleton(args.fine, args.vertices, _settings(args),
                             merge_tolerance=args.merge_tolerance, progress=not args.quiet)
    save_skeleton(skeleton, args.output)
    sc = skeleton.complex
    print(f"{args.fine}: {skeleton.n_fine_vertices} vertices -> skeleton with "
          f"{sc.n_vertices} vertices, {sc.n_edges} edges, {sc.n_triangles} triangles -> "
          f"{args.output} (ancestor map: {sidecar_path(args.output)})")


def cmd_edit(args):
    from .edit import edit_file

    new = edit_file(args.fine, args.skeleton, args.moved, args.output,
                    smoothing=args.smoothing, iterations=args.iterations)
    print(f"{args.fine}: {len(new)} vertices deformed to follow {args.moved} -> {args.output}")


# -------------------------------------------------------------------- view
def cmd_view(args):
    from .psc import PSC
    from .viewer import write_viewer

    name = str(args.psc)
    if name.endswith(".psc.jsonl") or name.endswith(".psc"):
        psc = PSC.load(args.psc)
    else:  # a mesh: encode it first (default GSlim settings)
        from .gslim import encode
        from .io import load

        psc = encode(load(args.psc)[0], progress=True)
    if args.vertices is not None and not 1 <= args.vertices <= psc.n_vertices:
        raise CLIError(f"--vertices must lie in [1, {psc.n_vertices}], got {args.vertices}")
    output = args.output or str(Path(name).with_suffix("")).removesuffix(".psc") + ".html"
    write_viewer(psc, output, title=args.title, initial_vertices=args.vertices)
    print(f"{args.psc}: viewer for {psc.n_vertices} levels of detail -> {output}")


# ------------------------------------------------------------------ parser
def add_parsers(sub) -> None:
    from .cli_model import add_sampling_options

    p = sub.add_parser("refine", help="add detail to a coarse mesh with a trained model")
    p.add_argument("coarse", metavar="COARSE")
    p.add_argument("checkpoint", metavar="CKPT")
    p.add_argument("-n", type=int, default=8)
    p.add_argument("-o", "--output", required=True, metavar="DIR")
    p.add_argument("--ratio", type=float,
                   help="stop at this multiple of the input's vertex count (default: EOS)")
    p.add_argument("--max-vertices", type=int, help="stop at this vertex count")
    p.add_argument("--move-input", action="store_true",
                   help="let the model move the input's vertices (default: they stay put)")
    add_sampling_options(p, batch_size=8, max_tokens_help="token budget per shape, prompt "
                         "included")
    p.set_defaults(func=cmd_refine)

    from .cli import _add_gslim_options
    from .deform import ITERATIONS, SMOOTHING

    p = sub.add_parser("skeleton", help="a coarse handle mesh of a fine mesh (its PSC state "
                       "with K vertices) and every fine vertex's ancestor")
    p.add_argument("fine", metavar="FINE")
    p.add_argument("--vertices", type=int, required=True, metavar="K")
    p.add_argument("-o", "--output", required=True, metavar="SKELETON.obj")
    p.add_argument("--merge-tolerance", type=float, default=0.0,
                   help="merge vertices closer than this (default 0: exact duplicates only)")
    _add_gslim_options(p)
    p.set_defaults(func=cmd_skeleton)

    p = sub.add_parser("edit", help="deform a fine mesh to follow a moved skeleton")
    p.add_argument("fine", metavar="FINE")
    p.add_argument("--skeleton", required=True, metavar="SKELETON.obj")
    p.add_argument("--moved", required=True, metavar="MOVED_SKELETON.obj",
                   help="the skeleton with its vertices moved (same vertex order)")
    p.add_argument("-o", "--output", required=True, metavar="OUT")
    p.add_argument("--smoothing", type=float, default=SMOOTHING,
                   help="pull length in skeleton edge lengths: larger is smoother and "
                   f"stiffer (default {SMOOTHING})")
    p.add_argument("--iterations", type=int, default=ITERATIONS, help="ARAP rounds")
    p.set_defaults(func=cmd_edit)

    p = sub.add_parser("view", help="PSC (or mesh) -> one self-contained HTML "
                       "level-of-detail viewer")
    p.add_argument("psc", metavar="PSC_OR_MESH")
    p.add_argument("-o", "--output", help="the HTML file (default: beside the PSC)")
    p.add_argument("--title")
    p.add_argument("--vertices", type=int, help="the level shown first (default: all)")
    p.set_defaults(func=cmd_view)
