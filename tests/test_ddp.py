"""Two ranks on the CPU (DDP's process group, gloo): they read disjoint parts of the shards,
a spawned worker's group is released before it exits, and a two-rank training run keeps
SampleMetrics' schedule across a resume."""

import os

import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from test_train import compose_tiny, real_steps

from armesh.data.datamodule import TokenShards
from armesh.data.preprocess import PreprocessSettings, preprocess
from armesh.data.sources import procedural


def _read(rank, world, directory, port, out):
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    dist.init_process_group("gloo", rank=rank, world_size=world)
    try:
        samples = [tuple(x.tolist()) for x in TokenShards(directory, "train", shuffle=True)]
        gathered = [None] * world
        dist.all_gather_object(gathered, samples)
        if rank == 0:
            torch.save(gathered, out)
    finally:
        dist.destroy_process_group()


def _teardown_in_worker(rank, port, out):
    from test_model import tiny_info

    from armesh.model.module import ARMeshLM

    dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port}", rank=0, world_size=1)
    ARMeshLM(tiny_info()).teardown("fit")
    torch.save(dist.is_initialized(), out)


def test_a_spawned_workers_gloo_group_is_released_and_the_main_ones_kept(tmp_path):
    """ddp_spawn's workers exit after the module's teardown: their group is destroyed
    while Python is alive. The main process's group may be the user's own: it stays."""
    from armesh.model.module import release_spawned_gloo_group

    port = 28500 + os.getpid() % 1000
    out = tmp_path / "initialized.pt"
    mp.spawn(_teardown_in_worker, args=(port, str(out)), nprocs=1, join=True)
    assert torch.load(out) is False
    release_spawned_gloo_group()  # no group at all: nothing to do
    dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port + 1}", rank=0,
                            world_size=1)
    try:
        release_spawned_gloo_group()
        assert dist.is_initialized()
    finally:
        dist.destroy_process_group()


def test_two_ranks_see_disjoint_data(tmp_path):
    settings = PreprocessSettings(source={"name": "ddp-test"}, n_augment=1, vocab_size=700,
                                  val_fraction=0.2, shard_size=3)
    directory = preprocess(list(procedural(2)), tmp_path, settings, progress=False)
    everything = [tuple(x.tolist()) for x in TokenShards(directory, "train", shuffle=False)]
    out = tmp_path / "gathered.pt"
    port = 29500 + os.getpid() % 1000
    mp.spawn(_read, args=(2, str(directory), port, str(out)), nprocs=2, join=True)
    first, second = torch.load(out)
    assert first and second and not set(first) & set(second)
    assert sorted(first + second) == sorted(everything)


def test_sample_metrics_schedule_survives_a_two_rank_resume(tmp_path):
    """Two CPU ranks (Lightning's ddp_spawn, gloo), SampleMetrics every 3rd validation:
    a run cut off after 2 steps and resumed to 4 samples at step 3 only, because rank
    zero's count travels in the checkpoint (a count restarted at 0 would not sample)."""
    from omegaconf import open_dict

    from armesh.train import train

    cfg = real_steps(compose_tiny("demo", tmp_path, data_paths=None), 2)  # procedural
    with open_dict(cfg):
        cfg.trainer.update(accelerator="cpu", devices=2, strategy="ddp_spawn")
        cfg.callbacks.sample_metrics = {
            "_target_": "armesh.callbacks.SampleMetrics", "every_n_validations": 3,
            "n_samples": 2, "n_reference": 4, "max_vertices": 6, "max_tokens": 400,
            "points": 256, "output_dir": str(tmp_path / "out")}
    train(cfg)
    last = tmp_path / "out" / "checkpoints" / "last.ckpt"
    passes = tmp_path / "out" / "samples"
    assert not list(passes.glob("step*.png"))
    with open_dict(cfg):
        cfg.trainer.max_steps = 4
        cfg.ckpt_path = str(last)
    train(cfg)
    checkpoint = torch.load(last, map_location="cpu", weights_only=False)
    assert checkpoint["global_step"] == 4
    assert checkpoint["callbacks"]["SampleMetrics"] == {"validations": 4}
    assert sorted(p.name for p in passes.glob("step*.png")) == ["step000003.png"]
