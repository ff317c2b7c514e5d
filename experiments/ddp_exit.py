"""How often a two-rank CPU ddp_spawn fit aborts a rank at exit, with the spawned
worker's gloo group destroyed in teardown (`release_spawned_gloo_group`, what ARMeshLM
does) and without it; for ARMeshLM and for a bare one-layer LightningModule.

    python experiments/ddp_exit.py [--fits 40]

Each fit is 3 steps in a fresh `Trainer(strategy="ddp_spawn", devices=2)`: ARMeshLM is a
tiny model (2 x 64) on random packed batches; the bare module a 32 x 32 linear layer. A
fit fails when `mp.spawn` reports a rank that died (SIGABRT: "terminate called without an
active exception"). The arms alternate, so host load falls on all alike. Writes
experiments/results/ddp_exit.md.
"""

from __future__ import annotations

import argparse
import logging
import time
import warnings

import lightning as L
import torch
from torch.multiprocessing import ProcessExitedException
from torch.utils.data import DataLoader, Dataset

from armesh.model.checkpoint import CheckpointInfo
from armesh.model.module import ARMeshLM, release_spawned_gloo_group

VOCAB, SEQ = 64, 32
RELEASED = ("ARMeshLM as shipped (group released in teardown)",
            "bare linear module, group released in teardown")


class RandomPacked(Dataset):
    """Packed rows as the data module gives them: ids, next-id targets, one document."""

    def __len__(self):
        return 16

    def __getitem__(self, i):
        g = torch.Generator().manual_seed(i)
        ids = torch.randint(0, VOCAB, (SEQ + 1,), generator=g)
        return {"idx": ids[:-1], "targets": ids[1:], "doc_ids": torch.zeros(SEQ, dtype=torch.long)}


class WithoutRelease(ARMeshLM):
    """The module as it was before: teardown leaves the gloo group to the interpreter's exit."""

    def teardown(self, stage):
        pass


class Bare(L.LightningModule):
    """One linear layer: the smallest module DDP wraps; teardown does nothing."""

    def __init__(self):
        super().__init__()
        self.net = torch.nn.Linear(SEQ, SEQ)

    def training_step(self, batch, batch_idx):
        return self.net(batch["idx"].float()).square().mean()

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=1e-3)


class BareReleased(Bare):
    def teardown(self, stage):
        release_spawned_gloo_group()


def tiny_module(cls):
    if issubclass(cls, Bare):
        return cls()
    model = dict(vocab_size=VOCAB, n_layer=2, n_head=4, n_embd=64, max_seq_len=SEQ)
    info = CheckpointInfo(model=model, tokenizer_json="", tokenizer_sha256="",
                          penalties=(0, 1, 1), categories=[], conditional=False,
                          n_categories=0, cache_key="", cache_dir="")
    return cls(info, lr=1e-3, warmup_steps=1, total_steps=3)


def one_fit(cls) -> bool:
    trainer = L.Trainer(accelerator="cpu", devices=2, strategy="ddp_spawn", max_steps=3,
                        logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, num_sanity_val_steps=0)
    try:
        trainer.fit(tiny_module(cls), DataLoader(RandomPacked(), batch_size=4))
    except ProcessExitedException as exc:  # a rank died by a signal; a rank's error raises
        print(f"  {cls.__name__}: {exc}", flush=True)
        return False
    return True


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--fits", type=int, default=40, help="fits per arm")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    warnings.filterwarnings("ignore")
    logging.getLogger("lightning").setLevel(logging.ERROR)
    arms = {RELEASED[0]: ARMeshLM,
            "ARMeshLM without the release (teardown does nothing)": WithoutRelease,
            RELEASED[1]: BareReleased,
            "bare linear module, without the release": Bare}
    failed = dict.fromkeys(arms, 0)
    start = time.perf_counter()
    for i in range(args.fits):
        for name, cls in arms.items():
            failed[name] += not one_fit(cls)
        print(f"fit {i + 1}/{args.fits}: {failed}", flush=True)
    minutes = (time.perf_counter() - start) / 60
    out = args.out or ROOT / "experiments" / "results" / "ddp_exit.md"
    write_report(failed, args.fits, minutes, out)
    print(f"wrote {out}")


def write_report(failed: dict, fits: int, minutes: float, out) -> None:
    """The table, and the released arms pooled against the others (Fisher's exact test)."""
    from scipy.stats import fisher_exact

    released = sum(failed[name] for name in RELEASED)
    kept = sum(failed.values()) - released
    pooled = fits * len(RELEASED)
    p = fisher_exact([[released, pooled - released], [kept, pooled - kept]]).pvalue
    lines = ["# Two-rank CPU ddp_spawn fits: ranks aborting at exit", "",
             f"Command: `python experiments/ddp_exit.py --fits {fits}` on {machine()}, "
             f"torch {torch.__version__}, lightning {L.__version__}; {minutes:.1f} min.", "",
             "| module | fits | failed (a rank died) |", "|---|---|---|"]
    lines += [f"| {name} | {fits} | {n} |" for name, n in failed.items()]
    lines += ["", f"Pooled: {released} of {pooled} fits failed with the group released, "
              f"{kept} of {pooled} without (Fisher's exact test, two-sided p = {p:.1g})."]
    with open(out, "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    from _shared import ROOT, machine

    main()
