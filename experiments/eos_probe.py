"""P(EOS) at split boundaries: does a PSC model know when a shape is done?

    python experiments/eos_probe.py NAME=RUN_DIR [NAME=RUN_DIR ...]

Teacher-forced on the val sequences of each run's cache (at the true end, at the
boundaries within the last 10% of a shape's vertices, within the first half) and on the
run's own final samples (RUN_DIR/samples, at the boundaries past `--vertices`, a
training shape's mean vertex count). A boundary is an id after which the grammar
expects a vsid or EOS. Prints one line per run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from armesh.data.datamodule import TokenShards
from armesh.generate.rank import teacher_forced_logits
from armesh.model.checkpoint import load_checkpoint
from armesh.tokens.state import AT_BOUNDARY, id_states


def boundary_eos(model, tokenizer, ids) -> tuple[np.ndarray, np.ndarray]:
    """(P(EOS) after each boundary id, vertices there) of one sequence. The k-th boundary
    (the root's first) has k + 1 vertices; they are counted, not read from the state's
    vertex field, which is clipped to its table size."""
    ids = [int(t) for t in ids]
    states = id_states(tokenizer, ids)[:-1]
    logits = teacher_forced_logits(model, ids, tokenizer)
    p_eos = torch.softmax(logits, dim=-1)[:, tokenizer.eos_id].numpy()
    at = np.flatnonzero(states[:, 0] == AT_BOUNDARY)
    return p_eos[at], np.arange(1, len(at) + 1)


def probe(checkpoint: Path, samples: Path, vertices: int) -> dict:
    model, tokenizer, info = load_checkpoint(checkpoint)
    model.eval()
    end, late, early = [], [], []
    for ids, _ in TokenShards(info.cache_dir, "val", shuffle=False).samples(with_info=True):
        p, n = boundary_eos(model, tokenizer, ids)
        end.append(p[-1])
        late += list(p[:-1][n[:-1] >= 0.9 * n[-1]])
        early += list(p[n < 0.5 * n[-1]])
    own = []
    for path in sorted(samples.glob("sample_*.ids.json")):
        p, n = boundary_eos(model, tokenizer, json.loads(path.read_text())["ids"])
        own += list(p[n >= vertices])
    return {"val_end": np.mean(end), "val_last_tenth": np.mean(late),
            "val_first_half": np.mean(early), "own_past": np.mean(own) if own else np.nan}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", help="NAME=RUN_DIR")
    parser.add_argument("--vertices", type=int, default=82)
    args = parser.parse_args(argv)
    for item in args.runs:
        name, sign, folder = item.partition("=")
        if not (name and sign and folder):
            parser.error(f"{item!r}: expected NAME=RUN_DIR (a run folder holding checkpoints/)")
        run = Path(folder)
        r = probe(run / "checkpoints" / "last.ckpt", run / "samples", args.vertices)
        print(f"{name}: P(EOS) at the true end of a val shape {r['val_end']:.3f}, at val "
              f"boundaries in its last 10% of vertices {r['val_last_tenth']:.4f}, in its "
              f"first half {r['val_first_half']:.5f}; own samples past {args.vertices} "
              f"vertices {r['own_past']:.4f}", flush=True)


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
