"""Checkpoints (the weights) and snapshots (the whole training state, to resume a job), written whole or not at all."""

from __future__ import annotations

import io
from pathlib import Path

import torch

from ablate.data.batches import Batches
from ablate.fs import atomic_write


def save_snapshot(path: Path, step: int, model, opt, sched, batches: Batches, average=None) -> None:
    state = {"step": step, "model": model.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(),
             "batches": batches.state(), "torch_rng": torch.get_rng_state()}
    if average is not None:  # the running mean of the weights (trainer.average_last)
        state["average"] = average.state_dict()
    _save(state, path)


def load_snapshot(path: Path, model, opt, sched, batches: Batches, average=None) -> int:
    try:
        state = torch.load(path, map_location=next(model.parameters()).device, weights_only=True)
    except Exception as err:
        raise OSError(f"the training snapshot {path} is unreadable ({err.__class__.__name__}); delete it to start "
                      "this job over") from None
    model.load_state_dict(state["model"])
    opt.load_state_dict(state["opt"])
    sched.load_state_dict(state["sched"])
    batches.restore({**state["batches"], "gen": state["batches"]["gen"].cpu()})
    torch.set_rng_state(state["torch_rng"].cpu())
    if average is not None and "average" in state:
        average.load_state_dict(state["average"])
    return int(state["step"])


def save_checkpoint(model: torch.nn.Module, path: Path) -> None:
    _save({k: v.contiguous() for k, v in model.state_dict().items()}, Path(path))


def _save(obj, path: Path) -> None:
    """torch.save, whole or not at all (torch's own file writer fails with an opaque RuntimeError on a full disk)."""
    buf = io.BytesIO()
    torch.save(obj, buf)
    atomic_write(path, buf.getbuffer())


def load_checkpoint(model: torch.nn.Module, path: Path) -> None:
    model.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))
