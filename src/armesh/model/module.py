"""The LightningModule: next-token cross-entropy over packed batches of BPE ids."""

from __future__ import annotations

import math
import multiprocessing
import time

import lightning as L
import torch
import torch.distributed as dist
import torch.nn.functional as F

from armesh.errors import is_number, setting_problem
from armesh.model.checkpoint import CheckpointInfo, load_weights, save_info
from armesh.model.network import GPT, GPTConfig, ModelConfigError, maybe_compile

__all__ = ["ARMeshLM", "warmup_cosine"]


def warmup_cosine(step: int, warmup: int, total: int, min_ratio: float) -> float:
    """Learning-rate factor: linear warm-up, then cosine decay to `min_ratio` at `total`;
    `total` -1 (Lightning's "no step limit", as with trainer.max_epochs) holds it at 1."""
    if step < warmup:
        return (step + 1) / max(1, warmup)
    if total < 0:
        return 1.0
    progress = min(1.0, (step - warmup) / max(1, total - warmup))
    return min_ratio + (1 - min_ratio) * 0.5 * (1 + math.cos(math.pi * progress))


# each optimizer setting's type, its rule as a test, and the rule's words for the message
OPTIMIZER_RULES = {
    "lr": (float, lambda v: v > 0, "> 0"),
    "weight_decay": (float, lambda v: v >= 0, ">= 0"),
    "warmup_steps": (int, lambda v: v >= 0, ">= 0"),
    "total_steps": (int, lambda v: v >= 1 or v == -1,
                    ">= 1, or -1 for no decay (it follows trainer.max_steps)"),
    "min_lr_ratio": (float, lambda v: 0 <= v <= 1, "in [0, 1]"),
    "grad_clip": (float | None, lambda v: v >= 0, ">= 0, or null for none"),
    "betas": (list, lambda v: len(v) == 2 and all(is_number(b) and 0 <= b < 1 for b in v),
              "two numbers in [0, 1)"),
}


def check_optimizer(**settings) -> None:
    """A ModelConfigError naming the `module.` key of the first unusable setting (torch
    would say "Invalid learning rate" from inside the optimizer, without the key)."""
    for name, value in settings.items():
        problem = setting_problem(f"module.{name}", value, *OPTIMIZER_RULES[name])
        if problem:
            raise ModelConfigError(problem)


def release_spawned_gloo_group() -> None:
    """Destroy the gloo process group of a worker that ddp_spawn started: it exits next.

    Lightning destroys only NCCL groups (at exit). A gloo group left to the interpreter's
    exit can abort the rank: its worker threads still hold work while Python finalizes
    ("terminate called without an active exception"): 12 of 80 two-rank CPU fits
    without this, none of 80 with it (experiments/results/ddp_exit.md). A group of the
    main process may be the user's own, so it is left alone."""
    if (dist.is_available() and dist.is_initialized() and dist.get_backend() == "gloo"
            and multiprocessing.parent_process() is not None):
        dist.destroy_process_group()


class ARMeshLM(L.LightningModule):
    """`info` is the checkpoint contract (model config, tokenizer, data settings) that
    every checkpoint of this module carries; `pretrained` a checkpoint whose weights
    start fine-tuning."""

    def __init__(self, info: CheckpointInfo, lr: float = 1e-4, weight_decay: float = 0.1,
                 betas=(0.9, 0.95), warmup_steps: int = 1000, total_steps: int = 100_000,
                 min_lr_ratio: float = 0.1, grad_clip: float = 1.0, pretrained: str | None = None):
        super().__init__()
        check_optimizer(lr=lr, weight_decay=weight_decay, warmup_steps=warmup_steps,
                        total_steps=total_steps, min_lr_ratio=min_lr_ratio, grad_clip=grad_clip,
                        betas=betas)
        # the contract travels as its own checkpoint entry, not among the hyperparameters
        self.save_hyperparameters(ignore=["info"])
        self.info = info
        config = GPTConfig.from_dict(info.model)
        self.model = GPT(config)
        if pretrained:
            load_weights(self.model, pretrained)
        # kept outside the module tree so checkpoints hold the plain model's keys
        self._compiled = [maybe_compile(self.model, config)]
        self._tick, self._tokens = None, 0

    def on_save_checkpoint(self, checkpoint):
        save_info(checkpoint, self.info)

    def forward(self, idx, doc_ids=None, state=None):
        return self.model(idx, doc_ids=doc_ids, state=state)

    def _step(self, batch):
        logits = self._compiled[0](batch["idx"], doc_ids=batch["doc_ids"],
                                   state=batch.get("state"))
        targets = batch["targets"]
        loss = F.cross_entropy(logits.float().flatten(0, 1), targets.flatten(), ignore_index=-100)
        mask = targets != -100
        acc = ((logits.argmax(-1) == targets) & mask).sum() / mask.sum().clamp(min=1)
        return loss, acc, int(mask.sum())

    def training_step(self, batch, batch_idx):
        loss, acc, n_tokens = self._step(batch)
        self._tokens += n_tokens
        now = time.perf_counter()
        if self._tick is not None and now > self._tick:
            self.log("train/tokens_per_s", self._tokens / (now - self._tick), prog_bar=True)
        self._tick, self._tokens = now, 0
        self.log("train/loss", loss, prog_bar=True)
        self.log("train/acc", acc)
        self.log("lr", self.optimizers().param_groups[0]["lr"])
        return loss

    def validation_step(self, batch, batch_idx):
        loss, acc, n_tokens = self._step(batch)
        self.log("val/loss", loss, prog_bar=True, batch_size=max(1, n_tokens), sync_dist=True)
        self.log("val/acc", acc, batch_size=max(1, n_tokens), sync_dist=True)

    def teardown(self, stage):
        release_spawned_gloo_group()

    def configure_gradient_clipping(self, optimizer, gradient_clip_val=None,
                                    gradient_clip_algorithm=None):
        self.clip_gradients(optimizer, gradient_clip_val=self.hparams.grad_clip,
                            gradient_clip_algorithm="norm")

    def configure_optimizers(self):
        decay = [p for p in self.parameters() if p.requires_grad and p.dim() >= 2]
        no_decay = [p for p in self.parameters() if p.requires_grad and p.dim() < 2]
        optimizer = torch.optim.AdamW(
            [{"params": decay, "weight_decay": self.hparams.weight_decay},
             {"params": no_decay, "weight_decay": 0.0}],
            lr=self.hparams.lr, betas=tuple(self.hparams.betas))
        h = self.hparams
        schedule = torch.optim.lr_scheduler.LambdaLR(
            optimizer, lambda step: warmup_cosine(step, h.warmup_steps, h.total_steps,
                                                  h.min_lr_ratio))
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": schedule, "interval": "step"}}
