"""Hydra entry point: `python -m armesh.train [+experiment=NAME] [key=value ...]`.

Composes `conf/train.yaml`, builds the token cache for the data settings (reused when
present and valid), trains with Lightning and leaves checkpoints that hold everything
needed to sample later (model config, tokenizer path and hash, penalties, categories).
"""

from __future__ import annotations

import os
from pathlib import Path

CONF_DIR = str(Path(__file__).resolve().parents[2] / "conf")


def build_datamodule(cfg):
    import hydra
    from omegaconf import OmegaConf

    from armesh.data.datamodule import ARMeshDataModule
    from armesh.data.preprocess import PreprocessSettings

    data = cfg.data
    source_cfg = OmegaConf.to_container(data.source, resolve=True)
    settings = PreprocessSettings(
        source=source_cfg, categories=list(data.categories), penalties=tuple(data.penalties),
        n_augment=data.n_augment, val_fraction=data.val_fraction, vocab_size=data.vocab_size,
        max_tokens=data.max_tokens, conditional=data.conditional, seed=cfg.seed)

    def source():  # data.categories both filters the shapes and numbers the category tokens
        return hydra.utils.instantiate(data.source, categories=list(data.categories))

    return ARMeshDataModule(source, settings, cache_root=cfg.paths.cache, context=data.context,
                            rows_per_batch=data.rows_per_batch, num_workers=data.num_workers,
                            categories=data.filter_categories,
                            preprocess_workers=data.preprocess_workers, seed=cfg.seed)


def train(cfg):
    import hydra
    import lightning as L
    from omegaconf import OmegaConf

    from armesh.model.module import ARMeshLM

    L.seed_everything(cfg.seed, workers=True)
    datamodule = build_datamodule(cfg)
    datamodule.prepare_data()
    datamodule.setup("fit")
    meta = datamodule.meta
    model_cfg = {**OmegaConf.to_container(cfg.model, resolve=True),
                 "vocab_size": meta["vocab_size"], "compile": cfg.compile}
    module_cfg = OmegaConf.to_container(cfg.module, resolve=True)
    lit = ARMeshLM(model=model_cfg, **module_cfg,
                   tokenizer=str(datamodule.directory / "tokenizer.json"),
                   data_info={"cache": str(datamodule.directory), "key": meta["key"],
                              "tokenizer_sha256": meta["tokenizer_sha256"],
                              "penalties": meta["settings"]["penalties"],
                              "categories": meta["settings"]["categories"],
                              "conditional": meta["settings"]["conditional"],
                              "n_categories": meta["n_categories"]})
    logger = hydra.utils.instantiate(cfg.logger) if cfg.get("logger") else False
    callbacks = [hydra.utils.instantiate(c) for c in (cfg.get("callbacks") or {}).values()]
    trainer = hydra.utils.instantiate(cfg.trainer, logger=logger or False, callbacks=callbacks)
    ckpt = cfg.ckpt_path
    if ckpt == "last":  # the newest last.ckpt of an earlier run of this task
        runs = sorted(Path(cfg.paths.root, "outputs", cfg.task_name).glob("*/checkpoints/last.ckpt"),
                      key=lambda p: p.stat().st_mtime)
        ckpt = str(runs[-1]) if runs else None
    trainer.fit(lit, datamodule=datamodule, ckpt_path=ckpt)
    if logger and type(logger).__name__ == "WandbLogger":
        import wandb

        wandb.finish()  # in a multirun, each job is its own run
    return trainer.callback_metrics.get("val/loss")


def main():
    import hydra

    from armesh.data.sources import DataError

    @hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="train")
    def _main(cfg):
        try:
            value = train(cfg)
        except DataError as exc:
            raise SystemExit(f"armesh.train: error: {exc}") from None
        return None if value is None else float(value)

    os.environ.setdefault("WANDB_MODE", "offline")
    _main()


if __name__ == "__main__":
    main()
