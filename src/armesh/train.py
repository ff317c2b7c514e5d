"""Hydra entry point: `python -m armesh.train [+experiment=NAME] [key=value ...]`.

Composes `conf/train.yaml` (the package `armesh.conf`), builds the token cache for the
data settings (reused when present and valid), trains with Lightning and leaves
checkpoints that hold everything needed to sample later (`armesh.model.checkpoint`).
The datamodule and the LightningModule are instantiated from the `_target_` of the
`data` and `module` groups.
"""

from __future__ import annotations

import os
from importlib.resources import files
from pathlib import Path

__all__ = ["CONF_DIR", "compose", "build_callbacks", "build_datamodule", "check_data_path",
           "check_pretrained", "path_problem", "check_settings", "checkpoint_info",
           "cpu_has_native_bf16", "fit_precision_to_cpu", "train", "main"]

CONF_DIR = str(files("armesh.conf"))

# what a source's data.source.path must hold, for the one-line error that a missing or
# wrong path stops with: (description, example, kind of path)
DATA_PATHS = {
    "armesh.data.sources.shapenet_meshgpt": (
        "MeshGPT's preprocessed ShapeNet pickle, or a folder of them",
        "/data/shapenet_meshgpt.pkl", "file or folder"),
    "armesh.data.sources.mesh_folder": (
        "a folder of OBJ/PLY/OFF/STL/GLB meshes (subfolders name the categories)",
        "/data/meshes", "folder"),
}
OTHER_DATA_PATH = ("the data", "/data/...", "file or folder")
PRETRAINED = ("the checkpoint of the pretraining run",
              "outputs/shapenet_pretrain/<date>/checkpoints/last.ckpt", "file")


def compose(overrides=()):
    """The training config for `overrides` outside a Hydra run (the `armesh preprocess`
    command): the paths Hydra would fill in point at the working directory."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from omegaconf import open_dict

    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = hydra_compose("train", overrides=list(overrides))
    with open_dict(cfg):
        cfg.paths.root = str(Path.cwd())
        cfg.paths.output = str(Path.cwd())
    return cfg


def _value(node, key: str):
    """node[key], `???` where a mandatory value is not set (also when reached through an
    interpolation, as the fine-tunes' `${pretrained}`)."""
    from omegaconf.errors import InterpolationToMissingValueError, MissingMandatoryValue

    try:
        return node[key]
    except (MissingMandatoryValue, InterpolationToMissingValueError):
        return "???"


def _path_problem(key: str, value, what: str, example: str, kind: str) -> str | None:
    hint = f"expected {what}, e.g. {key}={example}"
    if value is None or str(value) in ("", "???"):
        return f"{key} is not set: {hint}"
    path = Path(str(value)).expanduser()
    if not path.exists():
        return f"{key}={value}: no such {kind}; {hint}"
    if kind != "file or folder" and path.is_dir() != (kind == "folder"):
        return f"{key}={value}: not a {kind}; {hint}"
    return None


def _data_path_problem(cfg) -> str | None:
    source = cfg.data.source
    if "path" not in source.keys():
        return None
    expected = DATA_PATHS.get(source.get("_target_"), OTHER_DATA_PATH)
    return _path_problem("data.source.path", _value(source, "path"), *expected)


def _pretrained_problem(cfg) -> str | None:
    value = _value(cfg.module, "pretrained")
    return None if value is None else _path_problem("module.pretrained", value, *PRETRAINED)


def path_problem(cfg) -> str | None:
    """The first of data.source.path and module.pretrained that is not set or does not
    exist, as one line; None when both are usable. Imports neither torch nor Lightning,
    so a mistyped path stops the entry point in about a second, not eight."""
    return _data_path_problem(cfg) or _pretrained_problem(cfg)


def check_data_path(cfg) -> None:
    """Stop with one line (DataError) when the source needs a path that is not set or
    does not exist; reads no data."""
    from armesh.data.sources import DataError

    problem = _data_path_problem(cfg)
    if problem:
        raise DataError(problem)


def check_pretrained(cfg) -> None:
    """Stop with one line (CheckpointError) when a fine-tune's module.pretrained is not
    set or does not exist; null (train from scratch) passes."""
    from armesh.model.checkpoint import CheckpointError

    problem = _pretrained_problem(cfg)
    if problem:
        raise CheckpointError(problem)


def check_settings(cfg) -> None:
    """Stop before any preprocessing (which can take hours) or training when the model,
    the optimizer or the run's sampling defaults cannot be used (ModelConfigError,
    SamplingError, naming the key): the model is otherwise built after preprocessing, and
    the sampling defaults are first used at the very end, when SampleAtEnd draws."""
    from omegaconf import OmegaConf

    from armesh.data.datamodule import ARGUMENT_TYPES, argument_problem
    from armesh.errors import InputError, type_problem
    from armesh.generate.sampler import SAMPLING_DEFAULTS
    from armesh.generate.samples import SampleSettings, SamplingError
    from armesh.model.module import OPTIMIZER_RULES, check_optimizer
    from armesh.model.network import GPTConfig

    data = cfg.get("data") or {}
    problem = type_problem("seed", cfg.get("seed", 0), int) or argument_problem(
        {key: data[key] for key in ARGUMENT_TYPES if key in data})
    if problem:  # the data module's arguments before the model's: its keys interpolate them
        raise InputError(problem)
    # the cache decides the real vocabulary; any positive size checks the rest
    GPTConfig.from_dict({**OmegaConf.to_container(cfg.model, resolve=True), "vocab_size": 1})
    module = OmegaConf.to_container(cfg.module, resolve=True)
    check_optimizer(**{key: module[key] for key in OPTIMIZER_RULES if key in module})
    given = {key: value for key, value in (cfg.get("sampling") or {}).items()
             if key in SAMPLING_DEFAULTS and value is not None}
    try:
        SampleSettings(**given)
    except SamplingError as exc:
        raise SamplingError(f"sampling: {exc}") from None


def build_callbacks(cfg) -> list:
    """The run's callbacks; an unusable setting of one (an InputError its constructor
    raises, which Hydra's instantiate wraps) names its key, as `callbacks.NAME: ...`."""
    import hydra

    from armesh.errors import input_error_of

    callbacks = []
    for name, node in (cfg.get("callbacks") or {}).items():
        try:
            callbacks.append(hydra.utils.instantiate(node))
        except Exception as exc:  # re-raised unless it names a bad input
            cause = input_error_of(exc)
            if cause is None:
                raise
            raise type(cause)(f"callbacks.{name}: {cause}") from None
    return callbacks


def build_datamodule(cfg):
    """The datamodule of `cfg.data` (its `_target_`); checks the data path first."""
    import hydra

    check_data_path(cfg)
    return hydra.utils.instantiate(cfg.data, cache_root=cfg.paths.cache, seed=cfg.seed,
                                   grammar_state=bool(cfg.model.get("grammar_state", False)))


def checkpoint_info(cfg, datamodule):
    """The checkpoint contract of a prepared datamodule's cache and `cfg.model`."""
    from omegaconf import OmegaConf

    from armesh.model.checkpoint import CheckpointInfo

    meta = datamodule.meta
    settings = meta["settings"]
    model = {**OmegaConf.to_container(cfg.model, resolve=True),
             "vocab_size": meta["vocab_size"], "compile": cfg.compile}
    tokenizer_json = (datamodule.directory / "tokenizer.json").read_text(encoding="utf-8")
    return CheckpointInfo(
        model=model, tokenizer_json=tokenizer_json,
        tokenizer_sha256=meta["tokenizer_sha256"], penalties=settings["penalties"],
        categories=settings["categories"], conditional=settings["conditional"],
        n_categories=meta["n_categories"], cache_key=meta["key"],
        cache_dir=str(datamodule.directory), bound=meta.get("bound"),
        sampling=OmegaConf.to_container(cfg.sampling, resolve=True) if "sampling" in cfg else {},
        tokenizer_kind=meta.get("tokenizer", "psc"), quantize=settings.get("quantize"))


def sweep_subdir() -> str | None:
    """This job's folder name inside a multirun's sweep folder; None outside a multirun."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if not HydraConfig.initialized():
        return None
    config = HydraConfig.get()
    return str(config.sweep.subdir) if config.mode == RunMode.MULTIRUN else None


def last_checkpoint(cfg) -> str | None:
    """The newest last.ckpt of an earlier run of this task and tokenizer: of a single run
    (`outputs/<task>/*/`), or, in a multirun, of the same job of an earlier multirun
    (`multirun/<task>/*/<subdir>/`: the subdir is the job number, or what the
    experiment's hydra.sweep.subdir names), so a cut-off sweep continues job by job."""
    from armesh.model.checkpoint import CheckpointError, read_checkpoint

    root, subdir = Path(cfg.paths.root), sweep_subdir()
    if subdir is None:
        found = (root / "outputs" / cfg.task_name).glob("*/checkpoints/last.ckpt")
    else:
        found = (root / "multirun" / cfg.task_name).glob(f"*/{subdir}/checkpoints/last.ckpt")
    for path in sorted(found, key=lambda p: p.stat().st_mtime, reverse=True):
        try:
            info = read_checkpoint(path)[1]
        except CheckpointError:
            continue  # a checkpoint cut off while being written
        if info.tokenizer_kind == cfg.data.get("tokenizer", "psc"):
            return str(path)
    return None


def check_same_tokenizer(ckpt, meta) -> None:
    """A resumed run must see the ids its weights were trained on: a cache rebuilt with
    another tokenizer (another BPE) would silently scramble the embedding rows."""
    from armesh.model.checkpoint import CheckpointError, read_checkpoint

    info = read_checkpoint(ckpt)[1]
    if info.tokenizer_sha256 != meta["tokenizer_sha256"]:
        raise CheckpointError(f"{ckpt}: trained on another tokenizer than this run's cache "
                              f"({info.tokenizer_kind} {info.tokenizer_sha256[:12]} vs "
                              f"{meta.get('tokenizer', 'psc')} {meta['tokenizer_sha256'][:12]}); "
                              "resume with the data settings it was trained on")


def cpu_has_native_bf16() -> bool:
    """True where a bf16 matmul on this CPU is at most twice as slow as an fp32 one: CPUs
    with AVX512-BF16 or AMX. Elsewhere (AVX2-only x86, e.g. many AMD EPYCs) PyTorch
    emulates bf16: measured 57x slower than fp32 on a 2-core AVX2 EPYC (2048x256 @
    256x1024: 1.15 s against 0.020 s). Timed, not read from CPU flags: torch has no public
    query, and the timing is what the choice is about (about 0.1 s where emulated)."""
    import time

    import torch

    def best_time(dtype) -> float:
        a = torch.ones(256, 256, dtype=dtype)
        a @ a  # the first call sets up the kernel
        times = []
        for _ in range(5):  # the fastest of five: other processes only ever add time
            start = time.perf_counter()
            a @ a
            times.append(time.perf_counter() - start)
        return min(times)

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one thread: no waiting on a descheduled sibling thread
    try:
        return best_time(torch.bfloat16) <= 2 * best_time(torch.float32)
    finally:
        torch.set_num_threads(threads)


def fit_precision_to_cpu(cfg) -> None:
    """A CPU run asked for bf16 on a CPU without bf16 instructions trains in fp32 instead
    (the same losses, measured on an AMX CPU; bf16 would be tens of times slower), and
    says so: an experiment config keeps one precision for machines of both kinds."""
    trainer = cfg.trainer
    if trainer.get("accelerator") != "cpu" or not str(trainer.get("precision")).startswith("bf16"):
        return
    if cpu_has_native_bf16():
        return
    from omegaconf import open_dict

    print(f"armesh.train: bf16 is emulated on this CPU (no AVX512-BF16/AMX; a bf16 matmul "
          f"is over 2x slower than fp32): precision {trainer.precision} -> 32-true", flush=True)
    with open_dict(cfg):
        cfg.trainer.precision = "32-true"


def train(cfg):
    import hydra
    import lightning as L

    fit_precision_to_cpu(cfg)
    check_settings(cfg)
    callbacks = build_callbacks(cfg)  # before the preprocessing: a bad setting stops here
    datamodule = build_datamodule(cfg)
    check_pretrained(cfg)  # before the preprocessing, which can take hours
    L.seed_everything(cfg.seed, workers=True)
    datamodule.prepare_data()
    datamodule.setup("fit")
    # a partial: the contract is an object, which Hydra would merge into the config
    lit = hydra.utils.instantiate(cfg.module, _partial_=True)(info=checkpoint_info(cfg, datamodule))
    logger = hydra.utils.instantiate(cfg.logger) if cfg.get("logger") else False
    trainer = hydra.utils.instantiate(cfg.trainer, logger=logger or False, callbacks=callbacks)
    ckpt = cfg.ckpt_path
    if ckpt == "last":
        ckpt = last_checkpoint(cfg)
        if ckpt:
            print(f"armesh.train: resuming from {ckpt}", flush=True)
    if ckpt:
        check_same_tokenizer(ckpt, datamodule.meta)
    trainer.fit(lit, datamodule=datamodule, ckpt_path=ckpt)
    if logger and type(logger).__name__ == "WandbLogger":
        import wandb

        wandb.finish()  # in a multirun, each job is its own run
    return trainer.callback_metrics.get("val/loss")


def main():
    import hydra

    @hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="train")
    def _main(cfg):
        problem = path_problem(cfg)  # before torch and Lightning load (about 7 s)
        if problem:
            raise SystemExit(f"armesh.train: error: {problem}")
        # imported here: `--cfg job` prints the config without loading torch
        from armesh.errors import input_error_of

        try:
            value = train(cfg)
        except Exception as exc:  # re-raised unless it names a bad input
            cause = input_error_of(exc)  # also a DataError inside Hydra's instantiate
            if cause is None:
                raise
            # SystemExit passes Hydra's job runner, so a multirun stops the same way
            raise SystemExit(f"armesh.train: error: {cause}") from None
        return None if value is None else float(value)

    os.environ.setdefault("WANDB_MODE", "offline")
    _main()


if __name__ == "__main__":
    main()
