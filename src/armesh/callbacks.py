"""Lightning callbacks: sample during training and log the paper's metrics
(`SampleMetrics`); sample once training ends and write the samples (`SampleAtEnd`); fit
a run, learning-rate schedule included, into a wall-clock budget (`TimeBudget`).

At every `every_n_validations`-th validation run, on rank zero, the model samples
`n_samples` shapes with the constrained sampler (shared equally among the categories,
with `armesh generate`'s defaults: the checkpoint's coordinate bound, no filters), and
COV / MMD / 1-NNA (Chamfer) against `n_reference` shapes of the validation split (shared
equally among the categories too, as far as each has shapes) are logged per ratio of the
splits (10/20/50/100% by default) as `val/cov_cd_pct_r050`, `val/mmd_cd_x1e3_r050`,
`val/1nna_cd_pct_r050`, ...; a contact sheet of the full samples is written to the run
folder as `samples/step<global step>.png` and, with a wandb logger, logged as an image.
"""

from __future__ import annotations

import time
from pathlib import Path

import lightning as L

from armesh.errors import InputError, is_number, setting_problem

__all__ = ["SampleMetrics", "SampleAtEnd", "TimeBudget", "CallbackConfigError",
           "sample_module", "validation_references"]


class CallbackConfigError(InputError):
    """A callback setting that cannot be used (`armesh.train` names the callback)."""


def check_arguments(*checks) -> None:
    """Each check is (name, value, type, rule or None, the rule in words): the type
    first, then the rule, so that a mistyped value is refused in the constructor, before
    the preprocessing and training that come before the callback's first use."""
    for check in checks:
        problem = setting_problem(*check)
        if problem:
            raise CallbackConfigError(problem)


def at_least(least):
    return lambda value: value >= least


def ratio_check(ratios):
    return ("ratios", ratios, list, lambda r: len(r) > 0 and all(
        is_number(x) and 0 < x <= 1 for x in r), "a list of fractions in (0, 1]")


def sample_module(pl_module, n: int, seed: int = 0, **settings):
    """`n` samples of a training module's model, shared equally among its categories,
    with `armesh generate`'s defaults (the run's sampling settings and coordinate bound)."""
    from armesh.generate.sampler import resolve_categories, sample_categories, settings_for

    info = pl_module.info
    categories, n_categories = resolve_categories(None, info)
    settings = settings_for(info, seed=seed, batch_size=n, **settings)
    was_training = pl_module.model.training
    pl_module.model.eval()
    try:
        return sample_categories(pl_module.model, info.tokenizer(), n, settings, categories,
                                 n_categories, device=pl_module.device)
    finally:
        pl_module.model.train(was_training)


def validation_references(directory, n: int, n_categories: int) -> list:
    """`n` complexes of a cache's val split, shared equally among `n_categories`, as
    SampleMetrics' samples are (the shards hold the categories one after the other, so the
    first 64 val shapes of the procedural set are 52 chairs and 12 tables)."""
    from armesh.data.datamodule import decoded_shapes

    if n_categories > 1:
        return decoded_shapes(directory, "val", per_category=max(1, n // n_categories))
    return decoded_shapes(directory, "val", n)


class SampleMetrics(L.Callback):
    def __init__(self, every_n_validations: int = 1, n_samples: int = 16,
                 n_reference: int = 64, ratios=(0.1, 0.2, 0.5, 1.0),
                 max_vertices: int | None = None, max_tokens: int | None = None,
                 points: int = 2048, seed: int = 0, output_dir: str | None = None):
        check_arguments(("every_n_validations", every_n_validations, int, at_least(1), ">= 1"),
                        ("n_samples", n_samples, int, at_least(1), ">= 1"),
                        ("n_reference", n_reference, int, at_least(1), ">= 1"),
                        ratio_check(ratios),
                        ("max_vertices", max_vertices, int | None, at_least(1), ">= 1 or null"),
                        ("max_tokens", max_tokens, int | None, at_least(2), ">= 2 or null"),
                        ("points", points, int, at_least(1), ">= 1"),
                        ("seed", seed, int, None, ""),
                        ("output_dir", output_dir, str | None, None, ""))
        self.every_n_validations, self.n_samples = every_n_validations, n_samples
        self.n_reference = n_reference
        self.ratios, self.max_vertices, self.max_tokens = tuple(ratios), max_vertices, max_tokens
        self.points, self.seed, self.output_dir = points, seed, output_dir
        self._references = None
        self._validations = 0  # validation runs seen (they come every N steps, not epochs)

    # the count travels in the checkpoint: a resumed run keeps its schedule (with
    # every_n_validations=3, a run cut off after step 8,000 still samples at step 9,000)
    def state_dict(self) -> dict:
        return {"validations": self._validations}

    def load_state_dict(self, state_dict: dict) -> None:
        self._validations = int(state_dict.get("validations", 0))

    def _reference_clouds(self, trainer, n_categories: int):
        if self._references is None:
            from armesh.eval.metrics import sample_point_clouds

            shapes = validation_references(trainer.datamodule.directory, self.n_reference,
                                           n_categories)
            self._references = (sample_point_clouds(shapes, n=self.points, seed=1)
                                if shapes else None)
        return self._references

    def on_validation_epoch_end(self, trainer, pl_module):
        if trainer.sanity_checking or not trainer.is_global_zero:
            return
        self._validations += 1
        if self._validations % self.every_n_validations:
            return
        info = pl_module.info
        references = self._reference_clouds(trainer, len(info.categories or ()))
        if references is None:
            return
        from armesh.eval.metrics import mmd_cov_1nna, sample_point_clouds
        from armesh.eval.render import contact_sheet, render, save_png

        samples = sample_module(pl_module, self.n_samples, self.seed,
                                max_vertices=self.max_vertices, max_tokens=self.max_tokens)
        metrics = {}
        for ratio in self.ratios:
            lods = [s.lod(ratio) for s in samples]
            result = mmd_cov_1nna(sample_point_clouds(lods, n=self.points), references)
            tag = f"r{round(ratio * 100):03d}"
            metrics[f"val/cov_cd_pct_{tag}"] = result["cov_cd_pct"]
            metrics[f"val/mmd_cd_x1e3_{tag}"] = result["mmd_cd_x1e3"]
            metrics[f"val/1nna_cd_pct_{tag}"] = result["1nna_cd_pct"]
        pl_module.log_dict(metrics, rank_zero_only=True)
        names = [info.categories[s.category] if s.category is not None else "" for s in samples]
        sheet = contact_sheet([render(s.lod(), size=128) for s in samples],
                              columns=min(8, len(samples)),
                              labels=[f"{i} {name}" for i, name in enumerate(names)])
        folder = Path(self.output_dir or trainer.default_root_dir) / "samples"
        save_png(folder / f"step{trainer.global_step:06d}.png", sheet)  # one per pass
        logger = trainer.logger
        if logger is not None and type(logger).__name__ == "WandbLogger":
            logger.log_image(key="val/samples", images=[sheet])


def weights_of(trainer) -> str:
    """The checkpoint holding the weights at the end of fit: this run's last one, else the
    one it resumed from (a finished run resumed saves none)."""
    callback = trainer.checkpoint_callback
    saved = getattr(callback, "last_model_path", "") if callback is not None else ""
    return saved or trainer.ckpt_path or "end of training (not saved)"


class SampleAtEnd(L.Callback):
    """Once training ends (rank zero): `n_samples` samples, shared equally among the
    categories, written by `armesh generate`'s writer into `output_dir` (PSCs, OBJs per
    ratio, viewer pages, `contact_sheet.png` with a row per category); prints where.
    `pictures=False` writes no PNGs (a GPU host without a renderer: render them later)."""

    def __init__(self, output_dir: str, n_samples: int = 32, seed: int = 0,
                 ratios=(0.1, 0.2, 0.5, 1.0), max_tokens: int | None = None,
                 pictures: bool = True):
        check_arguments(("output_dir", output_dir, str, None, ""),
                        ("n_samples", n_samples, int, at_least(1), ">= 1"),
                        ("seed", seed, int, None, ""), ratio_check(ratios),
                        ("max_tokens", max_tokens, int | None, at_least(2), ">= 2 or null"),
                        ("pictures", pictures, bool, None, ""))
        self.output_dir, self.n_samples, self.seed = output_dir, n_samples, seed
        self.ratios, self.max_tokens, self.pictures = tuple(ratios), max_tokens, pictures

    def on_fit_end(self, trainer, pl_module):
        if not trainer.is_global_zero or trainer.fast_dev_run:
            return
        from armesh.generate.writer import stop_counts, write_samples

        samples = sample_module(pl_module, self.n_samples, self.seed, max_tokens=self.max_tokens)
        summary = write_samples(samples, self.output_dir, self.ratios,
                                category_names=pl_module.info.categories,
                                pictures=self.pictures,
                                sampling_meta={"checkpoint": weights_of(trainer),
                                               "seed": self.seed})
        where = (f"contact sheet: {Path(self.output_dir) / 'contact_sheet.png'}"
                 if self.pictures else "no pictures (armesh.generate.writer.write_pictures "
                 "draws them)")
        print(f"{len(samples)} samples (stops: {stop_counts(summary)}) -> {self.output_dir}; "
              f"{where}", flush=True)


class TimeBudget(L.Callback):
    """Ends training, learning-rate schedule included, within `minutes` of wall-clock time.

    `trainer.max_time` alone stops a run wherever the time runs out: mid-schedule, at a
    high learning rate. This callback times `measure_steps` optimizer steps (after
    `skip_steps`, which pay for compilation and warm-up), then plans the run's last step
    from the time left, less `margin` of the budget for validation and the end, and sets
    both `max_steps` and the module's cosine `total_steps` to it, so the run ends
    annealed. `max_steps` stays an upper bound. Every rank takes rank zero's plan. The
    plan travels in checkpoints: a resumed run keeps it instead of planning again."""

    def __init__(self, minutes: float, measure_steps: int = 50, skip_steps: int = 10,
                 margin: float = 0.1):
        check_arguments(("minutes", minutes, float, lambda v: v > 0, "> 0"),
                        ("measure_steps", measure_steps, int, at_least(1), ">= 1"),
                        ("skip_steps", skip_steps, int, at_least(0), ">= 0"),
                        ("margin", margin, float, lambda v: 0 <= v < 1, "in [0, 1)"))
        self.seconds, self.margin = minutes * 60.0, margin
        self.measure_steps, self.skip_steps = measure_steps, skip_steps
        self.planned_steps: int | None = None
        self._started = self._mark = None
        self._first_step = 0

    def state_dict(self):
        return {"planned_steps": self.planned_steps}

    def load_state_dict(self, state_dict):
        self.planned_steps = state_dict.get("planned_steps")

    def on_train_start(self, trainer, pl_module):
        self._started, self._mark = time.monotonic(), None
        self._first_step = trainer.global_step
        if self.planned_steps is not None:
            apply_last_step(trainer, pl_module, self.planned_steps)

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        if self.planned_steps is not None:
            return
        done = trainer.global_step - self._first_step
        if self._mark is None and done >= self.skip_steps:
            self._mark = (time.monotonic(), done)
        elif self._mark is not None and done - self._mark[1] >= self.measure_steps:
            now = time.monotonic()
            step_s = (now - self._mark[0]) / (done - self._mark[1])
            left = self.seconds * (1 - self.margin) - (now - self._started)
            planned = trainer.global_step + max(0, int(left / step_s))
            if trainer.max_steps not in (None, -1):
                planned = min(planned, trainer.max_steps)
            self.planned_steps = int(trainer.strategy.broadcast(planned, src=0))
            apply_last_step(trainer, pl_module, self.planned_steps)
            warmup = pl_module.hparams.get("warmup_steps", 0)
            if trainer.is_global_zero:
                print(f"TimeBudget: {step_s:.3f} s per step; training ends at step "
                      f"{self.planned_steps} (budget {self.seconds / 60:.1f} min)"
                      + (f", inside the {warmup}-step warm-up: the learning rate never "
                         f"decays" if self.planned_steps <= warmup else ""), flush=True)


def apply_last_step(trainer, pl_module, step: int) -> None:
    """Make `step` the run's last step and the end of its learning-rate schedule."""
    trainer.fit_loop.epoch_loop.max_steps = step
    if "total_steps" in pl_module.hparams:
        pl_module.hparams.total_steps = step
