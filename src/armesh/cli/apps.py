"""Application commands: refine, skeleton, edit, view."""

from __future__ import annotations

from pathlib import Path

from armesh.cli.common import (CLIError, add_gslim_options, add_merge_tolerance,
                               add_sampling_options, check_device, count, existing_file,
                               folder_option, gslim_settings)


# ------------------------------------------------------------------ refine
def cmd_refine(args):
    existing_file(args.coarse, "file")
    existing_file(args.checkpoint, "checkpoint")
    folder_option(args.output, "-o", "the refinements go to")
    check_device(args.device)
    from tqdm import tqdm

    from armesh.apps.refine import refine_file
    from armesh.cli.model import sample_settings
    from armesh.generate.sampler import resolve_category
    from armesh.model.checkpoint import load_checkpoint

    model, tokenizer, info = load_checkpoint(args.checkpoint, device=args.device)
    category, n_categories = resolve_category(args.category, info)
    penalties = info.penalties  # as in training
    settings = sample_settings(args, info, max_vertices=args.max_vertices)
    with tqdm(total=args.n * settings.rerank, desc="refinements", unit="shape",
              disable=args.quiet) as bar:
        result = refine_file(args.coarse, model, tokenizer, args.output, args.n, settings,
                             penalties=penalties, category=category,
                             n_categories=n_categories, ratio=args.ratio,
                             pin=not args.move_input, pictures=not args.no_render,
                             meta={"checkpoint": str(args.checkpoint)}, device=args.device,
                             progress=bar, quantize=info.quantize)
    summary, m = result["samples"], result["prompt_vertices"]
    shift = max(d["input_vertex_max_shift"] for d in summary)
    print(f"{args.coarse}: {m} vertices -> {len(summary)} refinements "
          f"({min(d['vertices'] for d in summary)}-{max(d['vertices'] for d in summary)} "
          f"vertices) -> {args.output}; input vertices moved by at most {shift:.2e}"
          + (f" after snapping to the model's {info.quantize}-cell grid (which moved them by "
             f"at most {result['input_snap_max_shift']:.2e})" if info.quantize else ""))


# ------------------------------------------------------------ skeleton, edit
def cmd_skeleton(args):
    from armesh.apps.skeleton import make_skeleton, save_skeleton, sidecar_path

    if not str(args.output).lower().endswith(".obj"):
        raise CLIError(f"{args.output}: the skeleton is written as OBJ (give a .obj name)")
    skeleton = make_skeleton(args.fine, args.vertices, gslim_settings(args),
                             merge_tolerance=args.merge_tolerance, progress=not args.quiet)
    save_skeleton(skeleton, args.output)
    sc = skeleton.complex
    print(f"{args.fine}: {skeleton.n_fine_vertices} vertices -> skeleton with "
          f"{sc.n_vertices} vertices, {sc.n_edges} edges, {sc.n_triangles} triangles -> "
          f"{args.output} (ancestor map: {sidecar_path(args.output)})")


def cmd_edit(args):
    from armesh.apps.edit import edit_file

    new = edit_file(args.fine, args.skeleton, args.moved, args.output,
                    smoothing=args.smoothing, iterations=args.iterations)
    print(f"{args.fine}: {len(new)} vertices deformed to follow {args.moved} -> {args.output}")


# -------------------------------------------------------------------- view
def cmd_view(args):
    from armesh.eval.viewer import write_viewer
    from armesh.geometry.psc import PSC, is_psc_path, psc_stem

    name = str(args.psc)
    if is_psc_path(name):
        psc = PSC.load(args.psc)
    else:  # a mesh: encode it first (default GSlim settings)
        from armesh.geometry.gslim import encode
        from armesh.geometry.io import load

        psc = encode(load(args.psc)[0], progress=True)
    if args.vertices is not None and not 1 <= args.vertices <= psc.n_vertices:
        raise CLIError(f"--vertices must lie in [1, {psc.n_vertices}], got {args.vertices}")
    stem = psc_stem(name) if is_psc_path(name) else Path(name).stem
    output = args.output or str(Path(name).with_name(stem + ".html"))
    write_viewer(psc, output, title=args.title, initial_vertices=args.vertices)
    print(f"{args.psc}: viewer for {psc.n_vertices} levels of detail -> {output}")


# ------------------------------------------------------------------ parser
def add_parsers(sub) -> None:
    p = sub.add_parser("refine", help="add detail to a coarse mesh with a trained model")
    p.add_argument("coarse", metavar="COARSE")
    p.add_argument("checkpoint", metavar="CKPT")
    p.add_argument("-n", type=count, default=8)
    p.add_argument("-o", "--output", required=True, metavar="DIR")
    p.add_argument("--ratio", type=float,
                   help="stop at this multiple of the input's vertex count (default: EOS)")
    p.add_argument("--max-vertices", type=int, help="stop at this vertex count")
    p.add_argument("--move-input", action="store_true",
                   help="let the model move the input's vertices (default: they stay put)")
    add_sampling_options(p, batch_size=8, max_tokens_help="token budget per shape, prompt "
                         "included")
    p.set_defaults(func=cmd_refine)

    from armesh.apps.deform_defaults import ITERATIONS, SMOOTHING

    p = sub.add_parser("skeleton", help="a coarse handle mesh of a fine mesh (its PSC state "
                       "with K vertices) and every fine vertex's ancestor")
    p.add_argument("fine", metavar="FINE")
    p.add_argument("--vertices", type=int, required=True, metavar="K")
    p.add_argument("-o", "--output", required=True, metavar="SKELETON.obj")
    add_merge_tolerance(p)
    add_gslim_options(p)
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
