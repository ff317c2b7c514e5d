"""Every experiment config composes and runs fast_dev_run on the CPU (tiny model); a
missing or wrong path stops with one line."""

import json
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import open_dict

from armesh.train import CONF_DIR, train

ROOT = Path(__file__).resolve().parents[1]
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
        cfg.module.pretrained = None  # the fine-tunes' mandatory value
        for name in ("sample_at_end", "sample_metrics"):  # few, short samples: untrained
            if name in cfg.callbacks:
                cfg.callbacks[name].n_samples = 4
                cfg.callbacks[name].max_tokens = 48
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

    from armesh.model.checkpoint import load_checkpoint, read_checkpoint
    from armesh.model.module import ARMeshLM

    train(real_steps(compose_tiny("demo", tmp_path, data_paths, ["data.quantize=64"]), 2))
    last = tmp_path / "out" / "checkpoints" / "last.ckpt"
    state, info = read_checkpoint(last)
    assert '"armesh-bpe"' in info.tokenizer_json
    assert info.penalties == (0.0, 1.0, 1.0)
    assert info.categories == ["chair", "table", "bench", "lamp"]
    assert info.conditional and info.n_categories == 4
    assert info.model["vocab_size"] == info.tokenizer().vocab_size
    assert Path(info.cache_dir).name == info.cache_key
    assert info.bound == 0.501  # no augmentation: the unit cube and the fp16 margin
    assert info.quantize == 64  # refinement snaps its input to the training grid
    assert info.sampling == {"temperature": 1.0, "geometry_temperature": None,
                             "label_temperature": None, "coarse_temperature": None,
                             "coarse_vertices": 0, "top_k": None, "top_p": 0.9,
                             "keep_eos": False, "rerank": 1,
                             "rerank_branch": 0, "rerank_spread": 0.0}
    model, tokenizer, _ = load_checkpoint(last)
    assert tokenizer.sha256 == info.tokenizer_sha256
    hparams = torch.load(last, map_location="cpu", weights_only=False)["hyper_parameters"]
    assert hparams["lr"] == 1e-3 and "info" not in hparams
    finetune = ARMeshLM(info=info, pretrained=str(last), lr=1e-5)
    weight = state["transformer.wte.weight"]
    assert torch.equal(finetune.model.transformer.wte.weight, weight)
    assert torch.equal(model.transformer.wte.weight, weight)


def test_gpu_check_script_dry_run():
    script = ROOT / "experiments" / "gpu_check.py"
    proc = subprocess.run([sys.executable, str(script), "--dry-run"], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "| sdpa_mask |" in proc.stdout and "| eager |" in proc.stdout


@pytest.mark.parametrize("native, accelerator, expected", [
    (False, "cpu", "32-true"), (True, "cpu", "bf16-mixed"), (False, "gpu", "bf16-mixed")])
def test_bf16_on_a_cpu_without_bf16_instructions_trains_in_fp32(native, accelerator, expected,
                                                               tmp_path, data_paths,
                                                               monkeypatch, capsys):
    import armesh.train as entry

    monkeypatch.setattr(entry, "cpu_has_native_bf16", lambda: native)
    cfg = compose_tiny("tokenization_table", tmp_path, data_paths)
    assert cfg.trainer.precision == "bf16-mixed"
    with open_dict(cfg):
        cfg.trainer.accelerator = accelerator
    entry.fit_precision_to_cpu(cfg)
    assert cfg.trainer.precision == expected
    assert ("-> 32-true" in capsys.readouterr().out) == (expected == "32-true")


def test_cpu_bf16_probe_answers_on_this_torch():
    from armesh.train import cpu_has_native_bf16

    assert cpu_has_native_bf16() in (True, False)  # both dtypes' matmuls run and are timed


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
    assert list((tmp_path / "out" / "samples").glob("step*.png"))
    assert SampleMetrics().ratios == (0.1, 0.2, 0.5, 1.0)
    import torch

    checkpoint = torch.load(tmp_path / "out" / "checkpoints" / "last.ckpt", map_location="cpu",
                            weights_only=False)
    states = [v for k, v in checkpoint["callbacks"].items() if k.startswith("SampleMetrics")]
    assert states == [{"validations": 1}]  # what a resumed run's schedule counts from


def test_sample_metrics_counts_validation_runs_not_epochs():
    from types import SimpleNamespace

    from armesh.callbacks import SampleMetrics

    callback = SampleMetrics(every_n_validations=2)
    trainer = SimpleNamespace(sanity_checking=False, is_global_zero=True, current_epoch=0)
    callback.on_validation_epoch_end(trainer, None)  # the first run of the epoch: skipped
    with pytest.raises(AttributeError):  # the second, in the same epoch, samples
        callback.on_validation_epoch_end(trainer, None)


def test_sample_metrics_schedule_survives_a_resume():
    from types import SimpleNamespace

    from armesh.callbacks import SampleMetrics

    trainer = SimpleNamespace(sanity_checking=False, is_global_zero=True, current_epoch=0)
    before = SampleMetrics(every_n_validations=3)
    before.on_validation_epoch_end(trainer, None)
    before.on_validation_epoch_end(trainer, None)  # cut off after the second run
    resumed = SampleMetrics(every_n_validations=3)
    resumed.load_state_dict(before.state_dict())
    with pytest.raises(AttributeError):  # the third run overall samples, not the third after
        resumed.on_validation_epoch_end(trainer, None)
    fresh = SampleMetrics(every_n_validations=3)
    fresh.on_validation_epoch_end(trainer, None)  # without the count it would skip


def test_sample_metrics_references_share_the_categories(tmp_path):
    from armesh.callbacks import validation_references
    from armesh.data.datamodule import decoded_records
    from armesh.data.preprocess import PreprocessSettings, preprocess
    from armesh.data.sources import procedural

    settings = PreprocessSettings(source={"name": "procedural", "n": 6}, n_augment=0,
                                  val_fraction=0.5, vocab_size=700, max_tokens=4096)
    out = preprocess(list(procedural(6, 0)), tmp_path, settings, progress=False)
    val = decoded_records(out, "val")
    first = [s.category for s in val[:4]]
    assert len(set(first)) < 4  # the shards hold the categories one after the other
    per_category = {}
    for shape in val:
        per_category.setdefault(shape.category, []).append(shape.complex)
    n = min(len(group) for group in per_category.values())
    references = validation_references(out, 4 * n, 4)
    assert len(references) == 4 * n
    expected = [c for group in per_category.values() for c in group[:n]]
    assert all(np.array_equal(a.vertices, b.vertices) for a, b in zip(references, expected))
    assert len(validation_references(out, 3, 1)) == 3  # one category: the first n


def run_train(cwd, *args):
    env = {**os.environ, "WANDB_MODE": "offline", "HYDRA_FULL_ERROR": "0"}
    return subprocess.run([sys.executable, "-m", "armesh.train", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


# (arguments, the key the message names, what it expects, the example override)
SHAPENET = ("data.source.path", "MeshGPT's preprocessed ShapeNet pickle",
            "data.source.path=/data/shapenet_meshgpt.pkl")
FOLDER = ("data.source.path", "a folder of OBJ/PLY/OFF/STL/GLB meshes",
          "data.source.path=/data/meshes")
PRETRAINED = ("module.pretrained", "the checkpoint of the pretraining run",
              "module.pretrained=outputs/shapenet_pretrain/")
BAD_PATHS = {
    "pretrain_unset": (["+experiment=shapenet_pretrain"], *SHAPENET),
    "pretrain_missing_file": (["+experiment=shapenet_pretrain", "data.source.path={tmp}/none.pkl"],
                              *SHAPENET),
    "multirun_unset": (["-m", "+experiment=shapenet_pretrain", "data.penalties=[0,1,1],[0,10,1]"],
                       *SHAPENET),
    "thingi_unset": (["+experiment=thingi10k_fit"], *FOLDER),
    "thingi_missing_folder": (["+experiment=thingi10k_fit", "data.source.path={tmp}/none"],
                              *FOLDER),
    "thingi_file_not_folder": (["+experiment=thingi10k_fit", "data.source.path={pickle}"],
                               *FOLDER),
    "mesh_folder_unset": (["data=mesh_folder"], *FOLDER),
    "shapenet_group_unset": (["data=shapenet_meshgpt"], *SHAPENET),
    "finetune_data_unset": (["+experiment=shapenet_finetune_chair"], *SHAPENET),
    "finetune_pretrained_unset": (["+experiment=shapenet_finetune_lamp",
                                   "data.source.path={pickle}"], *PRETRAINED),
    "finetune_pretrained_missing": (["+experiment=shapenet_finetune_table",
                                     "data.source.path={pickle}",
                                     "module.pretrained={tmp}/none.ckpt"], *PRETRAINED),
    "multirun_finetune_unset": (["-m", "+experiment=shapenet_finetune_bench",
                                 "data.source.path={pickle}", "module.lr=1e-5,2e-5"],
                                *PRETRAINED),
}


@pytest.mark.parametrize("case", sorted(BAD_PATHS))
def test_missing_or_wrong_path_stops_with_one_line(case, tmp_path, data_paths):
    args, key, expected, example = BAD_PATHS[case]
    args = [a.format(tmp=tmp_path, pickle=data_paths / "shapenet.pkl") for a in args]
    proc = run_train(tmp_path, *args)
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    line = proc.stderr.strip().splitlines()[-1]
    assert line.startswith("armesh.train: error: ") and key in line, proc.stderr[-2000:]
    assert expected in line and example in line, line
    assert not (tmp_path / "data" / "cache").exists()  # stopped before any preprocessing


@pytest.mark.parametrize("override, line", [
    # raised inside Hydra's instantiate of the datamodule, which wraps it in its own error
    ("data.augment_scale=[2,1]",
     "data.augment_scale: [2, 1] is not a range [low, high] with 0 < low <= high"),
    # used first by SampleAtEnd, after the whole run, unless checked at the start
    ("sampling.top_k=0", "sampling: top_k must be >= 1 (leave it out for none), got 0"),
    ("sampling.temperature=0", "sampling: temperature must be > 0"),
    # the model and the optimizer are built after preprocessing, which can take hours
    ("model.n_head=3", "model.n_embd=256 is not divisible by model.n_head=3"),
    ("module.lr=-1", "module.lr=-1; expected > 0"),
    ("trainer.max_steps=0", "module.total_steps=0; expected >= 1, or -1 for no decay (it "
                            "follows trainer.max_steps)"),
    ("data.val_fraction=1.5", "data.val_fraction=1.5; expected 0 <= it < 1"),
    ("data.penalties=[1,2]", "data.penalties must be three finite numbers >= 0, got (1, 2)"),
    ("data.n_augment=-1", "data.n_augment=-1; expected >= 0 copies"),
    ("data.source.n_per_category=0",
     "data.source.n_per_category=0; expected >= 1 shape per category"),
    # the callbacks are built after the preprocessing, and SampleAtEnd's settings used
    # after the whole run, unless they are built first
    ("callbacks.sample_at_end.n_samples=abc",
     "callbacks.sample_at_end: n_samples='abc'; expected an integer"),
    ("data.vocab_size=16k", "data.vocab_size='16k'; expected an integer"),
])
def test_a_bad_setting_stops_with_one_line_before_preprocessing(override, line, tmp_path):
    proc = run_train(tmp_path, "+experiment=demo", override)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert proc.stderr.strip().splitlines()[-1] == f"armesh.train: error: {line}"
    assert not (tmp_path / "data" / "cache").exists()


# a value of the wrong type (Hydra reads 16k as a string) is refused with its key before
# any preprocessing, not met as a TypeError by the first arithmetic on it
MISTYPED = {
    "data.vocab_size=16k": "data.vocab_size='16k'; expected an integer",
    "data.val_fraction=abc": "data.val_fraction='abc'; expected a number",
    "data.penalties=abc": "data.penalties='abc'; expected a list",
    "data.augment_scale=[a,b]": "data.augment_scale: ['a', 'b'] is not a range",
    "data.rows_per_batch=abc": "data.rows_per_batch='abc'; expected an integer",
    "data.context=abc": "data.context='abc'; expected an integer",
    "data.filter_categories=chair": "data.filter_categories='chair'; expected a list or null",
    "data.source.n_per_category=1.5": "data.source.n_per_category=1.5; expected an integer",
    "model.n_layer=abc": "model.n_layer='abc'; expected an integer",
    "model.grammar_state=yes": "model.grammar_state='yes'; expected true or false",
    "module.lr=abc": "module.lr='abc'; expected a number",
    "module.warmup_steps=1.5": "module.warmup_steps=1.5; expected an integer",
    "module.betas=[0.9,1.5]": "module.betas=[0.9, 1.5]; expected two numbers in [0, 1)",
    "sampling.top_p=abc": "sampling: top_p='abc'; expected a number or null",
    "seed=abc": "seed='abc'; expected an integer",
    "callbacks.sample_at_end.n_samples=abc":
        "callbacks.sample_at_end: n_samples='abc'; expected an integer",
    "callbacks.sample_at_end.ratios=[0.5,2]":
        "callbacks.sample_at_end: ratios=[0.5, 2]; expected a list of fractions in (0, 1]",
}


@pytest.mark.parametrize("override", sorted(MISTYPED))
def test_a_mistyped_setting_is_named_before_any_preprocessing(override, tmp_path):
    from armesh.errors import InputError
    from armesh.train import build_callbacks, build_datamodule, check_settings

    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("train", overrides=["+experiment=demo", override])
    with open_dict(cfg):
        cfg.paths.root = cfg.paths.output = str(tmp_path)
    with pytest.raises(Exception) as info:  # Hydra wraps the data module's own error
        check_settings(cfg)
        build_callbacks(cfg)
        next(build_datamodule(cfg).shapes())  # the source is read lazily
    error = info.value if isinstance(info.value, InputError) else info.value.__cause__
    assert isinstance(error, InputError) and MISTYPED[override] in str(error), info.value
    assert not (tmp_path / "data").exists()


def test_a_wrong_path_stops_before_torch_is_imported(tmp_path):
    """The entry point checks its paths before loading torch and Lightning (about 7 s on
    2 cores), so a mistyped path stops at once, in a multirun too."""
    code = ("import sys\nfrom armesh.train import main\n"
            "sys.argv = ['armesh.train', '-m', '+experiment=thingi10k_fit', 'seed=1,2']\n"
            "try:\n    main()\nexcept SystemExit as exc:\n"
            "    print('torch' in sys.modules, 'lightning' in sys.modules, exc)\n")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    last = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else ""
    assert last.startswith("False False armesh.train: error: data.source.path"), (
        proc.stdout + proc.stderr)[-2000:]


@pytest.mark.parametrize("name", ["shapenet_pretrain", "shapenet_finetune_chair"])
def test_cfg_job_prints_the_config_with_mandatory_values_unset(name, tmp_path):
    proc = run_train(tmp_path, f"+experiment={name}", "--cfg", "job")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"task_name: {name}" in proc.stdout and "path: ???" in proc.stdout


def test_demo_ends_with_samples_of_every_category(tmp_path, data_paths, capsys):
    """The README's main job prints where its contact sheet is; one row per category."""
    import json

    train(real_steps(compose_tiny("demo", tmp_path, data_paths), 2))
    out = tmp_path / "out" / "samples"
    assert f"contact sheet: {out / 'contact_sheet.png'}" in capsys.readouterr().out
    rows = json.loads((out / "samples.json").read_text())
    assert [r["category"] for r in rows] == ["chair", "table", "bench", "lamp"]
    assert (out / "contact_sheet.png").stat().st_size > 0
    assert_pictures_redrawn(out)


def assert_pictures_redrawn(samples):
    """write_pictures redraws a sample folder's PNGs (not SampleMetrics' step*.png) byte
    for byte."""
    from armesh.generate.writer import write_pictures

    drawn = {p.name: p.read_bytes() for p in samples.glob("*.png")
             if not p.name.startswith("step")}
    for name in drawn:
        (samples / name).unlink()
    assert write_pictures(samples, (0.1, 0.2, 0.5, 1.0)) == samples / "contact_sheet.png"
    assert {name: (samples / name).read_bytes() for name in drawn} == drawn


@pytest.mark.parametrize("kind", ["face_order", "bpt"])
def test_face_tokenizer_runs_end_to_end(kind, tmp_path, data_paths):
    """A face-order tokenizer through the cache, training, checkpoint, sampler and writer."""
    import json

    from armesh.model.checkpoint import load_checkpoint
    from armesh.tokens.tokenizers import face_tokenizer_from_json

    cfg = real_steps(compose_tiny("tokenization_table", tmp_path, data_paths,
                                  [f"tokenizer={kind}",
                                   "+callbacks@callbacks.sample_metrics=sample_metrics"]), 2)
    with open_dict(cfg):
        cfg.callbacks.sample_at_end.max_tokens = 64
        cfg.data.source.n_per_category = 8  # a val split for SampleMetrics' references
    train(cfg)
    model, tokenizer, info = load_checkpoint(tmp_path / "out" / "checkpoints" / "last.ckpt")
    assert info.tokenizer_kind == kind and tokenizer.kind == kind
    assert info.model["vocab_size"] == tokenizer.vocab_size and not info.conditional
    rows = json.loads((tmp_path / "out" / "samples" / "samples.json").read_text())
    assert len(rows) == 4 and all(r["category"] is None for r in rows)
    for row in rows:
        record = json.loads((tmp_path / "out" / "samples" /
                             f"sample_{row['sample']:03d}.ids.json").read_text())
        decoded = face_tokenizer_from_json(record["tokenizer_json"]).decode(record["ids"])
        assert decoded.complex.n_triangles == row["triangles"]
        assert (tmp_path / "out" / "samples" / f"sample_{row['sample']:03d}_r010.obj").exists()
    assert list((tmp_path / "out" / "samples").glob("step*.png"))  # SampleMetrics ran
    assert_pictures_redrawn(tmp_path / "out" / "samples")  # no PSC here: from the OBJs
    # the command line: generate, then evaluate the face-order samples
    from armesh.cli.main import main

    checkpoint = str(tmp_path / "out" / "checkpoints" / "last.ckpt")
    assert main(["generate", checkpoint, "-n", "2", "-o", str(tmp_path / "gen"),
                 "--max-tokens", "64", "--no-render", "-q", "--top-p", "0.5",
                 "--keep-eos"]) == 0
    assert len(list((tmp_path / "gen").glob("sample_*.ids.json"))) == 2
    assert main(["evaluate", str(tmp_path / "gen"), "--reference", "procedural:100000:1",
                 "--no-fid", "--points", "64"]) == 0
    assert main(["generate", checkpoint, "-n", "1", "-o", str(tmp_path / "gen2"),
                 "--max-vertices", "5"]) == 2  # a PSC-only option: one clear error


def test_tokenization_table_sweep_resumes_job_by_job_and_reports(tmp_path):
    """The real multirun (three tokenizers), cut off and run again: every job resumes
    from its own last.ckpt; then the table script reads both sweeps (the newer wins)."""
    args = ["+experiment=tokenization_table", "model=tiny", "data.source.n_per_category=4",
            "data.vocab_size=700", "data.val_fraction=0.3", "data.n_augment=0",
            "trainer.max_steps=2", "trainer.val_check_interval=2", "trainer.limit_val_batches=1",
            "callbacks.sample_at_end.n_samples=3", "callbacks.sample_at_end.max_tokens=100",
            "trainer.enable_progress_bar=false"]
    first = subprocess.run([sys.executable, "-m", "armesh.train", *args], cwd=tmp_path,
                           capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr[-2000:]
    assert "resuming" not in first.stdout
    second = subprocess.run([sys.executable, "-m", "armesh.train", *args], cwd=tmp_path,
                            capture_output=True, text=True, timeout=600)
    assert second.returncode == 0, second.stderr[-2000:]
    sweeps = sorted((tmp_path / "multirun" / "tokenization_table").iterdir())
    assert len(sweeps) == 2
    for kind in ("psc", "face_order", "bpt"):
        assert f"resuming from {sweeps[0] / kind / 'checkpoints' / 'last.ckpt'}" in second.stdout
    report = tmp_path / "report"
    proc = subprocess.run([sys.executable, str(ROOT / "experiments" / "tokenization_table.py"),
                           *map(str, sweeps), "-o", str(report), "--n-reference", "4",
                           "--points", "128"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = [line for line in (report / "table.md").read_text().splitlines()
            if line.startswith(("| psc", "| face_order", "| bpt"))]
    assert len(rows) == 3
    assert all((report / f"sheet_{kind}.png").exists() for kind in ("psc", "face_order", "bpt"))
    table = (report / "table.md").read_text()
    again = subprocess.run(proc.args, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-2000:]
    assert again.stdout.count("unchanged, row reused") == 3  # a finished job is not redone
    assert (report / "table.md").read_text() == table
    for sweep in sweeps:  # psc's run folders lost (a new machine): its stored row stays
        shutil.rmtree(sweep / "psc")
    kept = subprocess.run([*proc.args, "--keep-rows"], capture_output=True, text=True,
                          timeout=600)
    assert kept.returncode == 0, kept.stderr[-2000:]
    assert "psc: no job in the sweeps given, row kept" in kept.stdout
    assert (report / "table.md").read_text() == table


def test_resume_refuses_a_checkpoint_of_another_tokenizer(tmp_path, data_paths):
    from armesh.model.checkpoint import CheckpointError

    cfg = real_steps(compose_tiny("demo", tmp_path, data_paths), 1)
    train(cfg)
    last = tmp_path / "out" / "checkpoints" / "last.ckpt"
    other = compose_tiny("demo", tmp_path, data_paths, ["data.vocab_size=650"])
    with open_dict(other):
        other.ckpt_path = str(last)
        other.data.vocab_size = 650  # another BPE: another cache, other ids
    with pytest.raises(CheckpointError, match="another tokenizer"):
        train(other)


def budget_run(tmp_path, data_paths, max_steps, **budget):
    """A real demo run under a TimeBudget; returns its last checkpoint."""
    import torch

    cfg = real_steps(compose_tiny("demo", tmp_path, data_paths), max_steps)
    with open_dict(cfg):
        cfg.trainer.val_check_interval = 10_000  # no validation: time only training steps
        cfg.callbacks.sample_at_end.pictures = False
        cfg.module.warmup_steps = 0  # a run this short would end inside the warm-up
        cfg.callbacks.time_budget = {"_target_": "armesh.callbacks.TimeBudget", **budget}
    train(cfg)
    return torch.load(tmp_path / "out" / "checkpoints" / "last.ckpt", map_location="cpu",
                      weights_only=False)


class StepClock:
    """A clock that moves one second each time it is read: the plan becomes exact."""

    def __init__(self):
        self.now = 0.0

    def monotonic(self):
        self.now += 1.0
        return self.now


def test_time_budget_ends_the_run_annealed_at_its_planned_step(tmp_path, data_paths,
                                                               monkeypatch):
    import armesh.callbacks
    from armesh.model.module import warmup_cosine

    monkeypatch.setattr(armesh.callbacks, "time", StepClock())
    checkpoint = budget_run(tmp_path, data_paths, 1_000_000, minutes=0.1, skip_steps=2,
                            measure_steps=4, margin=0.0)
    # clock reads: 1 at the start, 2 after step 2, 3 after step 6: 0.25 s per step, and
    # 6 - 2 s left of the 6-s budget hold 16 more steps
    state = next(v for k, v in checkpoint["callbacks"].items() if k.startswith("TimeBudget"))
    assert state["planned_steps"] == 22
    assert checkpoint["global_step"] == 22  # stopped at the plan, not at max_steps
    hparams = checkpoint["hyper_parameters"]
    assert hparams["total_steps"] == 22  # the cosine schedule ends where the run does
    scheduler = checkpoint["lr_schedulers"][0]
    expected = warmup_cosine(scheduler["last_epoch"], 0, 22, hparams["min_lr_ratio"])
    assert scheduler["last_epoch"] >= 21
    assert scheduler["_last_lr"][0] == pytest.approx(hparams["lr"] * expected, rel=1e-9)
    assert expected < hparams["min_lr_ratio"] * 1.01  # annealed: at the schedule's floor


def test_time_budget_keeps_max_steps_as_the_upper_bound(tmp_path, data_paths):
    checkpoint = budget_run(tmp_path, data_paths, 8, minutes=60, skip_steps=1,
                            measure_steps=2)
    assert checkpoint["global_step"] == 8
    assert checkpoint["hyper_parameters"]["total_steps"] == 8
    samples = tmp_path / "out" / "samples"
    assert (samples / "samples.json").exists() and not list(samples.glob("*.png"))


def test_time_budget_plan_survives_a_resume():
    from types import SimpleNamespace

    from lightning.fabric.utilities.data import AttributeDict

    from armesh.callbacks import TimeBudget

    before = TimeBudget(minutes=5)
    before.planned_steps = 120
    resumed = TimeBudget(minutes=5)
    resumed.load_state_dict(before.state_dict())
    trainer = SimpleNamespace(global_step=60, is_global_zero=True, fit_loop=SimpleNamespace(
        epoch_loop=SimpleNamespace(max_steps=9000)))
    module = SimpleNamespace(hparams=AttributeDict(total_steps=9000))
    resumed.on_train_start(trainer, module)
    assert trainer.fit_loop.epoch_loop.max_steps == 120 and module.hparams.total_steps == 120
    resumed.on_train_batch_end(trainer, module, None, None, 0)  # no second plan
    assert resumed.planned_steps == 120
    with pytest.raises(ValueError):
        TimeBudget(minutes=0)


def test_gpu_generalize_bundle_dry_run_and_fetch(tmp_path):
    """Issue 10's prepared device call, end to end on the CPU: the bundle of a (tiny)
    cache, the device steps with the tiny model, and fetch's pictures and evaluation."""
    script = [sys.executable, str(ROOT / "experiments" / "gpu_generalize.py")]
    tiny = ["data.source.n_per_category=2", "data.n_augment=0", "data.vocab_size=700",
            "data.val_fraction=0.3", "data.context=4096", "data.max_tokens=4096"]
    env = {**os.environ, "WANDB_MODE": "offline"}

    def run(*args):
        proc = subprocess.run([*args], cwd=tmp_path, env=env, capture_output=True, text=True,
                              timeout=600)
        assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
        return proc.stdout

    bundle = ["--bundle", str(tmp_path / "bundle")]
    missing = subprocess.run([*script, "bundle", "--no-wheels", *bundle, *tiny], cwd=tmp_path,
                             env=env, capture_output=True, text=True, timeout=300)
    assert missing.returncode != 0 and "armesh preprocess" in missing.stderr
    run(sys.executable, "-m", "armesh.cli.main", "preprocess", "-q", "--experiment",
        "procedural_generalize", *tiny)
    assert "MiB of 64" in run(*script, "bundle", "--no-wheels", *bundle,
                              "--cache-root", str(tmp_path / "data" / "cache"), *tiny)
    out = tmp_path / "out"
    run(*script, "device", "--dry-run", *bundle, "--out", str(out), "--work",
        str(tmp_path / "work"), "--minutes", "0.1", *tiny, "callbacks.time_budget.skip_steps=1",
        "callbacks.time_budget.measure_steps=2", "callbacks.sample_at_end.n_samples=4",
        "callbacks.sample_at_end.max_tokens=48")
    log = (out / "train_stdout.log").read_text()
    assert "TimeBudget:" in log and "4 samples" in log
    fetched = tmp_path / "fetched"
    text = run(*script, "fetch", str(out / "gpu_generalize.tar.gz"), "-o", str(fetched),
               "--reference", "procedural:100000:1", "--train",
               str(next((tmp_path / "bundle" / "cache").iterdir())), "--points", "256")
    samples = fetched / "samples"
    assert f"contact sheet: {samples / 'contact_sheet.png'}" in text
    assert len(list(samples.glob("sample_*.png"))) == 8  # a picture and a LOD strip each
    import tarfile

    with tarfile.open(out / "gpu_generalize.tar.gz") as tar:
        names = tar.getnames()
    assert "samples/samples.json" in names and "csv/version_0/metrics.csv" in names
    assert not [n for n in names if n.endswith((".html", ".png"))]  # drawn here, not there
    result = json.loads((samples / "evaluation.json").read_text())
    assert result["novelty"]["training shapes"]["n_samples"] == 4
    assert (fetched / "csv").exists() and (fetched / "gpu_generalize.log").exists()
