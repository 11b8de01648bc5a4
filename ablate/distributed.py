"""Multi-process training with torch.distributed, launched by torchrun (one process per GPU, or per CPU
share with the gloo backend):

    torchrun --nproc_per_node=4 -m ablate.train variant=F trainer=gpu trainer.devices=4
    torchrun --nnodes=2 --nproc_per_node=4 --rdzv-backend=c10d --rdzv-endpoint=HEAD:29500 \\
        -m ablate.train variant=F trainer=gpu trainer.devices=4 trainer.nodes=2

Rank 0 owns the MLflow run, the checkpoint and the snapshot; every rank resumes from the snapshot after an
elastic restart (torchrun --max-restarts), since all of them read rank 0's job folder.
"""

from __future__ import annotations

import os

import torch

from ablate.recipe import TrainerConfig


def init_distributed(trainer: TrainerConfig, multirun: bool) -> int:
    """Join the process group torchrun describes; this process's rank."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if multirun:
        raise ValueError("trainer.devices/trainer.nodes > 1 trains one configuration across processes: launch a "
                         "single run with torchrun, not a -m sweep (sweep with a launcher, one job per variant)")
    if world != trainer.world_size:
        raise ValueError(f"trainer.devices x trainer.nodes = {trainer.world_size} processes, but WORLD_SIZE is {world}: "
                         f"launch with `torchrun --nnodes={trainer.nodes} --nproc_per_node={trainer.devices} -m ablate.train ...`")
    if not torch.distributed.is_initialized():
        from ablate.engine import torch_device

        device = torch_device(trainer)
        if device.type == "cuda":
            torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", "0")))
        torch.distributed.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return torch.distributed.get_rank()


def share(value):
    """Rank 0's value on every rank."""
    box = [value]
    torch.distributed.broadcast_object_list(box, src=0)
    return box[0]
