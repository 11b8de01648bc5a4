"""Evaluation over a split: every metric, the constant-velocity baseline's, and the decoder's diagnostics; and
the helpers the training step shares with it (the input's layout, the ego's speed, autocast, fp32 outputs)."""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from ablate import losses, metrics
from ablate.data.config import SAMPLE_KINDS as KINDS  # the world's kinds, then a log's (`real`)
from ablate.models import decode
from ablate.models.driver import Driver, DriverOutput
from ablate.raster.channels import CHANNELS, target_names
from ablate.recipe import LossWeights
from ablate.world.scenarios import EGO_LENGTH_M, EGO_WIDTH_M

ROUTE = CHANNELS.index("route")


def prepare(batch: dict[str, torch.Tensor], channels_last: bool, device: torch.device | None = None) -> torch.Tensor:
    x = batch["inputs"] if device is None else batch["inputs"].to(device, non_blocking=True)
    return x.contiguous(memory_format=torch.channels_last) if channels_last else x


def speed(batch: dict[str, torch.Tensor], device: torch.device | None = None) -> torch.Tensor:
    """The ego's current speed (m/s), for models that take it (model.ego_speed)."""
    v = batch["ego_past"][:, -1, 3].float()
    return v if device is None else v.to(device, non_blocking=True)


def autocast(device: torch.device, precision: str):
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16")


def to_float(out: DriverOutput, device: torch.device | None = None) -> DriverOutput:
    """Autocast's bf16 outputs back to fp32 (losses and metrics in full precision), optionally moved."""
    moved = {f.name: (v.float() if v.is_floating_point() else v).to(device or v.device) if isinstance(v, torch.Tensor) else v
             for f in dataclasses.fields(out) for v in [getattr(out, f.name)]}
    return DriverOutput(**moved)


def _finite_mean(v: torch.Tensor) -> float:
    finite = v[torch.isfinite(v)]
    return float(finite.mean()) if len(finite) else float("nan")


RATIO_FLOOR_M = 0.01  # ADE / CV is not given (NaN) where CV's ADE is below this: a standing ego, CV exact


@torch.no_grad()
def evaluate(model: Driver, loader, weights: LossWeights, dt: float, channels_last: bool = False,
             precision: str = "32", samples: dict[str, np.ndarray] | None = None,
             maps: dict[str, np.ndarray] | None = None) -> dict[str, float]:
    """Every metric over a split: the model's and the constant-velocity baseline's ADE/FDE, collision,
    off-road, attention entropy and the causal-attention scores, the loss terms (computed on the CPU), and
    the diagnostics of the decoder: per future step, per decoder, on decision samples and the rest, per
    scenario kind. `samples`, when given, receives the per-sample values (for paired comparisons); `maps` the
    per-sample attention maps and decoded waypoints (what the interpretability pass reads, so that it need not
    run the split again)."""
    device = next(model.parameters()).device
    model.eval()
    grid, K = model.grid, model.steps
    names = target_names(K)
    k0 = names.index("objects_k1")
    rows: dict[str, list[torch.Tensor]] = {}
    kept: dict[str, list[torch.Tensor]] = {}
    scenes: list[torch.Tensor] = []

    def add(name: str, v: torch.Tensor) -> None:
        rows.setdefault(name, []).append(v.detach().float().reshape(len(v), -1).squeeze(1))

    for batch in loader:
        with autocast(device, precision):
            out = model(prepare(batch, channels_last, device), speed(batch, device))
        out = to_float(out, torch.device("cpu"))
        for name in ("attention", "object_attention", "waypoints"):
            if maps is not None and getattr(out, name) is not None:
                kept.setdefault(name, []).append(getattr(out, name))
        t = losses.targets(batch, grid, K, weights.waypoint_sigma)
        _, terms = losses.total(out, t, weights)
        for k, v in terms.items():
            add(f"loss_{k}", v.expand(len(batch["inputs"])))
        gt = batch["ego_future"][..., :2].float()
        cv = metrics.constant_velocity(batch["ego_past"].float(), K, dt)
        add("ade", metrics.ade(out.waypoints, gt))
        add("fde", metrics.fde(out.waypoints, gt))
        add("cv_ade", metrics.ade(cv, gt))
        add("cv_fde", metrics.fde(cv, gt))
        add("_ade_k", (out.waypoints - gt).norm(dim=-1))  # (N, K)
        add("_cv_ade_k", (cv - gt).norm(dim=-1))
        add("_top1_k", (out.waypoint_logits.flatten(2).argmax(-1) == t.cell).float())
        add("ade_centre", metrics.ade(decode.argmax_centre(out.waypoint_logits, out.offset, grid), gt))
        add("ade_true_cell", metrics.ade(decode.true_cell(out.offset, t.cell, grid), gt))
        add("ade_soft", metrics.ade(out.soft_waypoints, gt))
        add("speed_error_mps", metrics.implied_speed_error(out.waypoints, gt, dt))
        add("_decision", metrics.decision(gt, cv))
        tg = batch["targets"].float() / 255.0
        masks = metrics.box_masks(out.waypoints, out.headings, EGO_LENGTH_M, EGO_WIDTH_M, grid.size_px, grid.m_per_px,
                                  grid.ego_ahead_frac)
        col, rate = metrics.collision(masks, tg[:, k0 : k0 + K], grid.m_per_px)
        add("collision_m2", col)
        add("collision_rate", rate)
        add("offroad_rate", metrics.offroad(masks, tg[:, names.index("drivable")]))
        add("_kind", batch["kind"])
        scenes.append(batch["seed"].long().reshape(-1))  # the world seed of each sample: what paired runs match on
        add("_nonroad", batch["cause_kinds"][:, 1:].any(1))  # some cause other than the road ahead
        # the trivial maps every attention is judged beside: uniform (lift 1; its peak a random cell) and the road
        # ahead (the ego's route as far as its speed carries it over the plan)
        road = metrics.road_ahead(batch["inputs"][:, ROUTE].float() / 255.0, batch["ego_past"][:, -1, 3], K * dt,
                                  grid.stride, grid.size_px, grid.m_per_px, grid.ego_ahead_frac)
        for k, v in metrics.cause_scores(road, t.cause).items():
            add(f"road_ahead_{k}", v)
        covered = t.cause.flatten(1)
        add("uniform_cause_hit", torch.where(covered.mean(1) > 0, (covered > 0).float().mean(1), float("nan")))
        for name, alpha in (("", out.attention), ("object_", out.object_attention)):
            if alpha is None:
                continue
            s, s_norm = metrics.entropy(alpha)
            add(f"{name}entropy", s)
            add(f"{name}entropy_norm", s_norm)
            for k, v in metrics.cause_scores(alpha, t.cause).items():
                add(f"{name}{k}", v)
            add(f"{name}cause_lift_over_baseline", metrics.lift_over_baseline(alpha, road, t.cause))
    cat = {k: torch.cat(v) for k, v in rows.items()}
    if maps is not None:
        maps.update({k: torch.cat(v).numpy() for k, v in kept.items()})
    if samples is not None:
        samples.update({k.lstrip("_"): v.numpy() for k, v in cat.items() if not k.startswith("loss_")})
        samples["scene"] = torch.cat(scenes).numpy().astype(np.int64)
    kind, decision, nonroad = cat.pop("_kind").long(), cat.pop("_decision").bool(), cat.pop("_nonroad").bool()
    out_metrics = {}
    out_metrics["top1"] = _finite_mean(cat["_top1_k"])
    for name in ("ade", "cv_ade", "top1"):  # per future step k: `ade_k3`
        for i, per_k in enumerate(cat.pop(f"_{name}_k").T, 1):
            out_metrics[f"{name}_k{i}"] = _finite_mean(per_k)
    for k, v in cat.items():
        out_metrics[k] = _finite_mean(v)
        if "cause_" in k:  # the causal-attention scores per scenario kind too: `cause_lift.traffic_light`
            for i, name in enumerate(KINDS):
                if (kind == i).any():
                    out_metrics[f"{k}.{name}"] = _finite_mean(v[kind == i])
            if nonroad.any():  # the headline: causes that are not the road itself
                out_metrics[f"{k}.nonroad"] = _finite_mean(v[nonroad])
    # ADE against constant velocity where the expert decides something (brakes, nudges, turns) and on the rest
    subsets = {"": torch.ones_like(decision), "decision_": decision, "rest_": ~decision}
    subsets.update({f"{name}.": kind == i for i, name in enumerate(KINDS)})
    for prefix, m in subsets.items():
        if not m.any():
            continue
        key = (lambda x, p=prefix: f"{x}.{p[:-1]}") if prefix.endswith(".") else (lambda x, p=prefix: f"{p}{x}")
        a, c = _finite_mean(cat["ade"][m]), _finite_mean(cat["cv_ade"][m])
        out_metrics.update({key("ade"): a, key("cv_ade"): c, key("ade_ratio"): a / c if c > RATIO_FLOOR_M else float("nan")})
        if prefix in ("decision_", "rest_"):  # the decoder's error decomposed on each: where the loss to CV comes from
            out_metrics.update({f"{prefix}{k}": _finite_mean(cat[k][m]) for k in ("ade_centre", "ade_true_cell", "ade_soft")})
    out_metrics["decision_share"] = float(decision.float().mean())
    return out_metrics
