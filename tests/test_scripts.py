"""The experiment scripts report a bad input as the `armesh` command does: one line
naming it, exit status 2, no traceback; a bug keeps its traceback."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


def shared():
    spec = importlib.util.spec_from_file_location("_shared", EXPERIMENTS / "_shared.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_run_script_turns_a_bad_input_into_one_line(capsys, monkeypatch):
    from armesh.model.checkpoint import CheckpointError

    helpers = shared()
    monkeypatch.setattr(sys, "argv", ["/somewhere/study.py"])

    def missing():
        raise CheckpointError("runs/x.ckpt: no such checkpoint")

    with pytest.raises(SystemExit) as stop:
        helpers.run_script(missing)
    assert stop.value.code == 2
    assert capsys.readouterr().err == "study.py: error: runs/x.ckpt: no such checkpoint\n"

    def failed_step():
        raise subprocess.CalledProcessError(2, ["armesh", "generate", "a b.ckpt"])

    with pytest.raises(SystemExit):
        helpers.run_script(failed_step)
    assert capsys.readouterr().err == ("study.py: error: a step failed with exit status 2: "
                                       "armesh generate 'a b.ckpt'\n")
    with pytest.raises(SystemExit) as stop:
        helpers.run_script(lambda: 3)
    assert stop.value.code == 3  # main's own status


def test_run_script_keeps_a_bugs_traceback():
    with pytest.raises(KeyError, match="settings"):
        shared().run_script(lambda: {}["settings"])


@pytest.mark.parametrize("script, argument", [("loss_by_kind.py", "{}"),
                                              ("eos_probe.py", "run={}")])
def test_a_script_given_a_missing_checkpoint_stops_in_one_line(script, argument, tmp_path):
    missing = tmp_path / "none.ckpt"
    proc = subprocess.run([sys.executable, str(EXPERIMENTS / script), argument.format(missing)],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    line, = proc.stderr.strip().splitlines()
    assert line.startswith(f"{script}: error: {missing}") and "no such checkpoint" in line


def test_eos_probe_refuses_a_run_without_its_name(tmp_path):
    """A bare path once became NAME=path with an empty folder: 'checkpoints/last.ckpt:
    no such checkpoint', about a file the user never named."""
    proc = subprocess.run([sys.executable, str(EXPERIMENTS / "eos_probe.py"), "runs/a.ckpt"],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == (
        "eos_probe.py: error: 'runs/a.ckpt': expected NAME=RUN_DIR (a run folder holding "
        "checkpoints/)")


def test_quantize_tokens_measures_the_snapped_offsets(tmp_path, capsys):
    """The study behind `data.quantize`: on a 256 grid more offset low bytes are 0, their
    entropy is lower and BPE needs fewer ids per shape than unsnapped; a grid of 1 cell
    is refused."""
    spec = importlib.util.spec_from_file_location("quantize_tokens",
                                                  EXPERIMENTS / "quantize_tokens.py")
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    out = tmp_path / "q.md"
    study.main(["-n", "2", "--levels", "0", "256", "--vocab-size", "600", "-o", str(out)])
    rows = [line.split("|")[1:-1] for line in out.read_text().splitlines()
            if line.startswith("| none") or line.startswith("| 256")]
    (raw, snapped) = [[cell.strip() for cell in row] for row in rows]
    assert float(snapped[5]) < float(raw[5])  # low-byte entropy
    assert int(snapped[6].rstrip("%")) > int(raw[6].rstrip("%"))  # zero low bytes
    assert int(snapped[7]) < int(raw[7])  # BPE ids per held-out shape
    with pytest.raises(SystemExit):
        study.main(["--levels", "1"])
    assert "--levels" in capsys.readouterr().err


def test_offset_lengths_reads_samples_as_it_encodes_training_shapes(tmp_path, tiny_checkpoint):
    """Samples that are the training shapes' own PSCs give the training row's medians;
    a range's median and count are the offsets' in the files; a folder without samples
    stops in one line naming it."""
    import json

    import numpy as np

    from armesh.data.procedural import generate_set
    from armesh.geometry.gslim import encode

    samples = tmp_path / "samples"
    samples.mkdir()
    for i, (_, _, sc) in enumerate(generate_set(1, seed=0)):
        encode(sc).save(samples / f"sample_{i:03d}.psc.jsonl")
    proc = subprocess.run([sys.executable, str(EXPERIMENTS / "offset_lengths.py"),
                           str(tiny_checkpoint), f"own={samples}", "--shapes", "1",
                           "--ranges", "0:5,10:30"],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    own, training = ([cell.strip() for cell in line.split("|")[2:-1]]
                     for line in proc.stdout.splitlines()
                     if line.startswith("| own") or line.startswith("| training"))
    assert own == training
    lengths = [np.linalg.norm([json.loads(line)["offset"] for line in
                               f.read_text().splitlines()[1:]], axis=1)
               for f in sorted(samples.glob("*.psc.jsonl"))]
    late = np.concatenate([a[10:30] for a in lengths])
    assert own[1] == f"{np.median(late):.4f} ({len(late)})"
    empty = tmp_path / "empty"
    empty.mkdir()
    proc = subprocess.run([sys.executable, str(EXPERIMENTS / "offset_lengths.py"),
                           str(tiny_checkpoint), f"none={empty}"],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    line, = proc.stderr.strip().splitlines()
    assert line.startswith(f"offset_lengths.py: error: {empty}: no sample_*.psc.jsonl")


def test_heldout_seeds_tabulates_evaluated_draws(tmp_path, tiny_checkpoint):
    """Two evaluated draws, the model's samples and the training shapes as "samples" (all
    near): a row each that repeats its evaluation's figures, their mean, and "near" split
    by how samples stopped, which adds up to the draws' near."""
    import json
    import re

    from armesh.model.checkpoint import read_checkpoint

    cache = read_checkpoint(tiny_checkpoint)[1].cache_dir
    drawn, copies = tmp_path / "drawn", tmp_path / "copies"
    steps = [[sys.executable, "-m", "armesh.cli.main", "generate", str(tiny_checkpoint), "-n",
              "4", "--max-tokens", "64", "-o", str(drawn), "-q"],
             [sys.executable, str(EXPERIMENTS / "reference_samples.py"), "training", cache,
              "-n", "1", "-o", str(copies)]]
    evaluations = [tmp_path / "eval-drawn", tmp_path / "eval-copies"]
    for samples, evaluation in zip((drawn, copies), evaluations):
        steps.append([sys.executable, "-m", "armesh.cli.main", "evaluate", str(samples),
                      "--reference", "procedural:100000:1", "--train", cache, "--no-fid",
                      "--points", "64", "-o", str(evaluation)])
    for step in steps:
        proc = subprocess.run(step, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr[-2000:]
    proc = subprocess.run([sys.executable, str(EXPERIMENTS / "heldout_seeds.py"),
                           *map(str, evaluations)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    near_pct, near, total = [], 0.0, 0
    for evaluation in evaluations:
        row, = [line.split("|")[1:-1] for line in lines if line.startswith(f"| {evaluation} ")]
        result = json.loads((evaluation / "evaluation.json").read_text())
        novelty = result["novelty"]["training shapes"]
        near_pct.append(novelty["near_pct"])
        near += novelty["near_pct"] * novelty["n_samples"] / 100
        total += novelty["n_samples"]
        assert row[2].strip() == f"{novelty['near_pct']:.1f}"
        assert row[7].strip() == f"{result['rows'][-1]['1nna_cd_pct']:.1f}"
    assert near_pct[1] == 100  # the training shapes themselves
    mean, = [line for line in lines if line.startswith("| **mean")]
    assert f"**{sum(near_pct) / 2:.1f} (" in mean
    shares = re.findall(r"(\d+\.\d)% of (\d+)", lines[-1])
    assert sum(int(n) for _, n in shares) == total
    assert abs(sum(float(p) * int(n) / 100 for p, n in shares) - near) < 0.01
    proc = subprocess.run([sys.executable, str(EXPERIMENTS / "heldout_seeds.py"), str(drawn)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "evaluation.json: no such file" in proc.stderr
