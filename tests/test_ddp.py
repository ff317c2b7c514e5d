"""Two ranks (DDP's process group, gloo on the CPU) read disjoint parts of the shards."""

import os

import torch
import torch.distributed as dist
import torch.multiprocessing as mp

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
