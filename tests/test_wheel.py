"""The wheel ships the configs (package armesh.conf) and `python -m armesh.train` finds
them in a plain install, away from the repository."""

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BUILD_INPUTS = ["pyproject.toml", "README.md", "CMakeLists.txt", "src", "conf"]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """The wheel, built offline from a copy of the tree (no build/ or egg-info left in
    the checkout, and none shared with a concurrent build)."""
    tree = tmp_path_factory.mktemp("tree")
    for name in BUILD_INPUTS:
        source = ROOT / name
        if source.is_dir():
            shutil.copytree(source, tree / name, ignore=shutil.ignore_patterns(
                "__pycache__", "*.egg-info", ".ruff_cache"))
        else:
            shutil.copy2(source, tree / name)
    dist = tmp_path_factory.mktemp("dist")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                           "--no-build-isolation", "-w", str(dist), str(tree)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (path,) = dist.glob("armesh-*.whl")
    return path


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory):
    """(environment, empty working directory) for running the wheel's armesh."""
    target = tmp_path_factory.mktemp("site")
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                           "--target", str(target), str(wheel)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    # python -S with site-packages on PYTHONPATH: the environment's packages without its
    # .pth hooks, so the checkout's editable install (a finder ahead of PYTHONPATH) stays
    # out and the wheel is what imports, as in a plain install
    paths = [str(target), sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(dict.fromkeys(paths)),
           "WANDB_MODE": "offline"}
    return target, env, tmp_path_factory.mktemp("empty")


PYTHON = [sys.executable, "-S"]


def test_wheel_holds_the_configs_and_every_package(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    assert "armesh/conf/train.yaml" in names
    experiments = sorted((ROOT / "conf" / "experiment").glob("*.yaml"))
    assert experiments
    for path in experiments:
        assert f"armesh/conf/experiment/{path.name}" in names
    for path in (ROOT / "conf").rglob("*.yaml"):  # groups and shared experiment parts
        assert f"armesh/conf/{path.relative_to(ROOT / 'conf').as_posix()}" in names
    for init in (ROOT / "src" / "armesh").rglob("__init__.py"):  # the packages list
        assert init.relative_to(ROOT / "src").as_posix() in names
    assert "armesh/eval/viewer.js" in names
    assert any(n.startswith("armesh/geometry/_gslim_core.") for n in names)  # the compiled core


def test_installed_wheel_is_the_one_imported(installed):
    target, env, cwd = installed
    code = ("import armesh, armesh.train as t; from armesh.geometry import core; "
            "print(armesh.__file__); print(t.CONF_DIR); assert core.native() is not None")
    proc = subprocess.run([*PYTHON, "-c", code], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-3000:]
    package, conf = (Path(line).resolve() for line in proc.stdout.split())
    assert package.is_relative_to(target.resolve())
    assert conf == target.resolve() / "armesh" / "conf"


@pytest.mark.parametrize("name", ["demo", "shapenet_pretrain"])
def test_installed_wheel_composes_experiments(installed, name):
    _, env, cwd = installed
    proc = subprocess.run([*PYTHON, "-m", "armesh.train", f"+experiment={name}",
                           "--cfg", "job"], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"task_name: {name}" in proc.stdout
    assert "_target_: armesh.data.datamodule.ARMeshDataModule" in proc.stdout
    assert list(cwd.iterdir()) == []  # printing the config writes nothing
