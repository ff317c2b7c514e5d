"""Lightning callback: sample during training and log the paper's metrics.

Every `every_n_epochs` epochs, on rank zero, the model samples `n_samples` shapes with
the constrained sampler, and COV / MMD / 1-NNA (Chamfer) against up to `n_reference`
shapes of the validation split are logged per ratio of the splits (10/20/50/100% by
default) as `val/cov_cd_pct_r050`, `val/mmd_cd_x1e3_r050`, `val/1nna_cd_pct_r050`, ...;
a contact sheet of the full samples is written to the run folder and, with a wandb
logger, logged as an image.
"""

from __future__ import annotations

from pathlib import Path

import lightning as L

__all__ = ["SampleMetrics"]


class SampleMetrics(L.Callback):
    def __init__(self, every_n_epochs: int = 1, n_samples: int = 16, n_reference: int = 64,
                 ratios=(0.1, 0.2, 0.5, 1.0), max_vertices: int | None = None,
                 max_tokens: int | None = None, points: int = 2048, seed: int = 0,
                 output_dir: str | None = None):
        self.every_n_epochs, self.n_samples = every_n_epochs, n_samples
        self.n_reference = n_reference
        self.ratios, self.max_vertices, self.max_tokens = tuple(ratios), max_vertices, max_tokens
        self.points, self.seed, self.output_dir = points, seed, output_dir
        self._references = None

    def _reference_clouds(self, trainer):
        if self._references is None:
            from armesh.data.datamodule import decoded_shapes
            from armesh.eval.metrics import sample_point_clouds

            shapes = decoded_shapes(trainer.datamodule.directory, "val", self.n_reference)
            self._references = (sample_point_clouds(shapes, n=self.points, seed=1)
                                if shapes else None)
        return self._references

    def on_validation_epoch_end(self, trainer, pl_module):
        if trainer.sanity_checking or not trainer.is_global_zero:
            return
        if (trainer.current_epoch + 1) % self.every_n_epochs:
            return
        references = self._reference_clouds(trainer)
        if references is None:
            return
        from armesh.eval.metrics import mmd_cov_1nna, sample_point_clouds
        from armesh.eval.render import contact_sheet, render, save_png
        from armesh.generate.sampler import SampleSettings, sample

        n_categories = pl_module.info.n_categories
        tokenizer = pl_module.info.tokenizer()
        settings = SampleSettings(max_vertices=self.max_vertices, max_tokens=self.max_tokens,
                                  seed=self.seed, batch_size=self.n_samples)
        was_training = pl_module.model.training
        pl_module.model.eval()
        try:
            samples = sample(pl_module.model, tokenizer, self.n_samples, settings,
                             category=0 if n_categories else None, n_categories=n_categories,
                             device=pl_module.device)
        finally:
            pl_module.model.train(was_training)
        metrics = {}
        for ratio in self.ratios:
            lods = [s.psc.lod(ratio=ratio) for s in samples]
            result = mmd_cov_1nna(sample_point_clouds(lods, n=self.points), references)
            tag = f"r{round(ratio * 100):03d}"
            metrics[f"val/cov_cd_pct_{tag}"] = result["cov_cd_pct"]
            metrics[f"val/mmd_cd_x1e3_{tag}"] = result["mmd_cd_x1e3"]
            metrics[f"val/1nna_cd_pct_{tag}"] = result["1nna_cd_pct"]
        pl_module.log_dict(metrics, rank_zero_only=True)
        sheet = contact_sheet([render(s.psc.lod(), size=128) for s in samples],
                              columns=min(8, len(samples)))
        folder = Path(self.output_dir or trainer.default_root_dir) / "samples"
        save_png(folder / f"epoch{trainer.current_epoch:04d}.png", sheet)
        logger = trainer.logger
        if logger is not None and type(logger).__name__ == "WandbLogger":
            logger.log_image(key="val/samples", images=[sheet])
