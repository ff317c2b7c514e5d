"""Every experiment config composes and runs fast_dev_run on the CPU (tiny model)."""

import pickle
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import open_dict

from armesh.train import CONF_DIR, train

EXPERIMENTS = sorted(p.stem for p in (Path(CONF_DIR) / "experiment").glob("*.yaml"))


def write_meshgpt_pickle(path):
    from armesh.data.procedural import generate

    names, vertices, faces = [], [], []
    for k, (synset, category) in enumerate([("03001627", "chair"), ("04379243", "table"),
                                            ("02828884", "bench"), ("03636649", "lamp")] * 2):
        sc = generate(category, k)
        names.append(f"{synset}_{k:04d}")
        vertices.append(sc.vertices.astype(np.float32))
        faces.append(sc.triangles)
    with open(path, "wb") as f:
        pickle.dump({"train": {"names": names, "vertices": vertices, "faces": faces}}, f)


def write_mesh_folder(folder):
    from armesh.data.procedural import generate
    from armesh.geometry.io import save

    folder.mkdir()
    for k in range(3):
        save(folder / f"thing{k}.obj", generate("lamp", k))


@pytest.fixture(scope="module")
def data_paths(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    write_meshgpt_pickle(root / "shapenet.pkl")
    write_mesh_folder(root / "things")
    return root


def compose_tiny(name, tmp_path, data_paths, overrides=(), logger="csv"):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("train", return_hydra_config=True,
                      overrides=[f"+experiment={name}", "model=tiny", f"logger={logger}",
                                 "trainer=cpu", *overrides])
    with open_dict(cfg):
        cfg.paths.root = str(tmp_path)
        cfg.paths.cache = str(tmp_path / "cache")
        cfg.paths.output = str(tmp_path / "out")
        cfg.trainer.fast_dev_run = True
        cfg.trainer.enable_progress_bar = False
        cfg.data.vocab_size = 700
        cfg.data.context = 4096
        cfg.data.max_tokens = 4096
        cfg.data.rows_per_batch = 1
        cfg.data.preprocess_workers = 1
        cfg.data.n_augment = 0
        cfg.data.val_fraction = 0.3
        if cfg.data.source._target_.endswith("procedural"):
            cfg.data.source.n_per_category = 2
        elif cfg.data.source._target_.endswith("shapenet_meshgpt"):
            cfg.data.source.path = str(data_paths / "shapenet.pkl")
        else:
            cfg.data.source.path = str(data_paths / "things")
        if cfg.module.pretrained == "???":
            cfg.module.pretrained = None
        cfg.hydra.runtime.output_dir = cfg.paths.output
    return cfg


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_experiment_fast_dev_run(name, tmp_path, data_paths):
    cfg = compose_tiny(name, tmp_path, data_paths)
    train(cfg)
    assert (tmp_path / "cache").exists()


def real_steps(cfg, steps):
    """A short real run (fast_dev_run switches loggers and checkpoints off)."""
    with open_dict(cfg):
        cfg.trainer.fast_dev_run = False
        cfg.trainer.max_steps = steps
        cfg.trainer.val_check_interval = 1
        cfg.trainer.limit_val_batches = 1
        cfg.callbacks.checkpoint.every_n_train_steps = 1
    return cfg


def test_checkpoint_holds_what_sampling_needs_and_starts_finetuning(tmp_path, data_paths):
    import torch

    from armesh.model.module import ARMeshLM

    train(real_steps(compose_tiny("demo", tmp_path, data_paths), 2))
    last = tmp_path / "out" / "checkpoints" / "last.ckpt"
    checkpoint = torch.load(last, map_location="cpu", weights_only=False)
    hparams = checkpoint["hyper_parameters"]
    assert '"armesh-bpe"' in checkpoint["armesh_tokenizer_json"]
    assert hparams["data_info"]["penalties"] == [0.0, 1.0, 1.0]
    assert hparams["data_info"]["categories"] == ["chair", "table", "bench", "lamp"]
    assert hparams["model"]["vocab_size"] > 0
    finetune = ARMeshLM(model=hparams["model"], pretrained=str(last), lr=1e-5)
    weight = checkpoint["state_dict"]["model.transformer.wte.weight"]
    assert torch.equal(finetune.model.transformer.wte.weight, weight)


def test_gpu_check_script_dry_run():
    import subprocess
    import sys

    script = Path(CONF_DIR).parent / "experiments" / "gpu_check.py"
    proc = subprocess.run([sys.executable, str(script), "--dry-run"], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "| sdpa_mask |" in proc.stdout and "| eager |" in proc.stdout


def test_wandb_logger_runs_offline(tmp_path, data_paths, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    train(real_steps(compose_tiny("demo", tmp_path, data_paths, logger="wandb"), 1))
    assert list((tmp_path / "out").rglob("*.wandb"))


def test_resume_from_checkpoint(tmp_path, data_paths):
    import torch

    cfg = real_steps(compose_tiny("demo", tmp_path, data_paths), 2)
    train(cfg)
    last = tmp_path / "out" / "checkpoints" / "last.ckpt"
    assert torch.load(last, map_location="cpu", weights_only=False)["global_step"] == 2
    with open_dict(cfg):
        cfg.trainer.max_steps = 3
        cfg.ckpt_path = str(last)
    train(cfg)
    assert torch.load(last, map_location="cpu", weights_only=False)["global_step"] == 3


def test_sample_metrics_callback_logs_per_ratio(tmp_path, data_paths):
    from armesh.callbacks import SampleMetrics

    cfg = real_steps(compose_tiny("demo", tmp_path, data_paths), 2)
    with open_dict(cfg):
        cfg.callbacks.sample_metrics = {
            "_target_": "armesh.callbacks.SampleMetrics", "n_samples": 3, "n_reference": 4,
            "max_vertices": 6, "max_tokens": 400, "points": 256,
            "output_dir": str(tmp_path / "out")}
        cfg.trainer.val_check_interval = None
        cfg.trainer.check_val_every_n_epoch = 1
        cfg.trainer.max_steps = -1
        cfg.trainer.max_epochs = 1
        cfg.callbacks.checkpoint.every_n_train_steps = None
    train(cfg)
    metrics = (tmp_path / "out" / "csv").rglob("metrics.csv")
    header = next(metrics).read_text().splitlines()[0]
    for tag in ("r010", "r020", "r050", "r100"):
        assert f"val/cov_cd_pct_{tag}" in header and f"val/1nna_cd_pct_{tag}" in header
    assert list((tmp_path / "out" / "samples").glob("epoch*.png"))
    assert SampleMetrics().ratios == (0.1, 0.2, 0.5, 1.0)
