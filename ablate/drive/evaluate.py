"""The closed-loop pass: drive the references and a policy over the first test scenes, judge every drive, and
aggregate; the per-scene rows go to a CSV beside the metrics."""

from __future__ import annotations

import csv
import dataclasses
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

from ablate.drive.causes import AttentionOverDrive, counterfactual_metrics, removable, without
from ablate.drive.config import ClosedLoopConfig
from ablate.drive.planner import IDMPlanner
from ablate.drive.replay import judge_log, replay
from ablate.drive.rollout import ConstantVelocity, Drive, Expert, ModelPolicy, Policy, TrackedExpert, run
from ablate.drive.rules import METRICS, RULES, aggregate, judge
from ablate.world.config import WorldConfig
from ablate.world.scenarios import build_spec
from ablate.world.scene import Scene
from ablate.world.spec import ScenarioSpec

log = logging.getLogger("ablate.drive")

HEADLINE = ("score", "collision_at_fault", "offroad", "red_light", "stop_sign", "crosswalk_yield", "speeding",
            "stuck", "progress", "ttc_min_s", "jerk_max")


@dataclass
class Drives:
    """One policy's drives over the scenes, judged."""

    policy: str
    rows: list[dict[str, float]]
    metrics: dict[str, float]  # closed_loop.<metric>[.<kind>]
    drives: list[Drive] = field(repr=False, default_factory=list)
    seconds: float = 0.0


@dataclass
class Scenes:
    """The scenes, and the expert's drives of them: every policy's yardstick (progress) and the causes."""

    seeds: list[int]
    kinds: list[str]
    causes: list[list[str]]
    reference: Drives
    logs: list[Scene] | None = None  # logged scenes (log replay, ablate/drive/replay.py), else the world's


def scenes(world: WorldConfig, first_seed: int, cfg: ClosedLoopConfig, specs: list[ScenarioSpec] | None = None) -> Scenes:
    """The first closed_loop.scenes scenes from `first_seed` (or the `specs` given: a suite's), with the expert's
    drives of them."""
    specs = specs if specs is not None else [build_spec(first_seed + i, world, None) for i in range(cfg.scenes)]
    t0 = time.perf_counter()
    ref = run(specs, world, Expert(), cfg.horizon_s, cfg.track_step, cfg.batch)
    seconds = time.perf_counter() - t0
    causes = [sorted({c.kind for c in Scene(d.spec, d.cfg, d.result, d.now, 0.0).causes}) for d in ref]
    kinds = [d.spec.kind for d in ref]
    rows = [judge(d, d, cfg.stuck_s) for d in ref]
    return Scenes([s.seed for s in specs], kinds, causes,
                  Drives("expert", rows, aggregate(rows, kinds, causes), ref, seconds))


def log_scenes(world: WorldConfig, logs: list[Scene], cfg: ClosedLoopConfig) -> Scenes:
    """Logged scenes (a log dataset's test split), with their logs' own drives: the expert of a log is its log."""
    t0 = time.perf_counter()
    ref = replay(logs, world, Expert(), cfg.horizon_s, cfg.track_step, cfg.batch)
    seconds = time.perf_counter() - t0
    rows = [judge_log(d, d, cfg.stuck_s) for d in ref]
    kinds, causes = [s.kind for s in logs], [list[str]() for _ in logs]
    return Scenes([s.seed for s in logs], kinds, causes, Drives("expert", rows, aggregate(rows, kinds, causes), ref,
                                                              seconds), logs)


def drive(policy: Policy, world: WorldConfig, sc: Scenes, cfg: ClosedLoopConfig, on_step=None) -> Drives:
    if isinstance(policy, Expert):
        return sc.reference
    t0 = time.perf_counter()
    if sc.logs is not None:
        drives = replay(sc.logs, world, policy, cfg.horizon_s, cfg.track_step, cfg.batch, on_step)
        rows = [judge_log(d, r, cfg.stuck_s) for d, r in zip(drives, sc.reference.drives)]
        return Drives(policy.name, rows, aggregate(rows, sc.kinds, sc.causes), drives, time.perf_counter() - t0)
    specs = [d.spec for d in sc.reference.drives]
    drives = run(specs, world, policy, cfg.horizon_s, cfg.track_step, cfg.batch, on_step)
    seconds = time.perf_counter() - t0
    rows = [judge(d, r, cfg.stuck_s) for d, r in zip(drives, sc.reference.drives)]
    return Drives(policy.name, rows, aggregate(rows, sc.kinds, sc.causes), drives, seconds)


class Validation:
    """The validation split's closed loop, for choosing a recipe (never the test scenes): the first
    closed_loop.val_scenes validation scenes, their expert drives made once, a model driven on them whenever asked."""

    def __init__(self, world: WorldConfig, first_seed: int, cfg: ClosedLoopConfig, raster, channels_last: bool,
                 logs=None) -> None:
        """`logs`: where the validation split is a log's, a function giving its first scenes (log replay)."""
        self.world, self.first_seed, self.raster, self.channels_last = world, first_seed, raster, channels_last
        self.cfg = dataclasses.replace(cfg, scenes=max(cfg.val_scenes, 1), counterfactuals=0, strips=False, suites=[],
                                       references=["expert"])
        self.logs = logs
        self._scenes: Scenes | None = None

    def __call__(self, model) -> dict[str, float]:
        """The model's val.closed_loop.<metric> (overall, not per kind), the model left in the mode it was in."""
        if self._scenes is None:
            self._scenes = (scenes(self.world, self.first_seed, self.cfg) if self.logs is None
                            else log_scenes(self.world, self.logs(self.cfg.scenes, self.cfg.horizon_s), self.cfg))
        training = model.training
        try:
            d = drive(ModelPolicy("model", model, self.raster, self.channels_last), self.world, self._scenes, self.cfg)
        finally:
            model.train(training)
        return {f"val.{k}": v for k, v in d.metrics.items() if k.count(".") == 1}


def reference_policies(names: list[str]) -> list[Policy]:
    """The reference policies by name (drive/config.py's POLICIES), fresh."""
    make: dict[str, type] = {"expert": Expert, "cv": ConstantVelocity, "idm": IDMPlanner, "tracked": TrackedExpert}
    return [make[n]() for n in names]


def references(world: WorldConfig, sc: Scenes, cfg: ClosedLoopConfig) -> list[Drives]:
    return [drive(p, world, sc, cfg) for p in reference_policies(cfg.references)]


def suites(policies: list[Policy], world: WorldConfig, first_seed: int, cfg: ClosedLoopConfig) -> dict[str, dict[str, float]]:
    """Every suite of closed_loop.suites, closed_loop.suite_scenes scenes each, driven by the expert and each
    policy: per policy name, its closed_loop.suite.<suite>.{pass,scenes}."""
    from ablate.drive import suites as stress

    out: dict[str, dict[str, float]] = {}
    for name in cfg.suites:
        specs = stress.specs(name, world, first_seed, cfg.suite_scenes)
        sc = scenes(world, first_seed, cfg, specs)
        log.info("closed loop: suite %s, %d scenes (%s)", name, len(specs), stress.SUITES[name].what)
        for dr in [sc.reference, *(drive(p, world, sc, cfg) for p in policies if not isinstance(p, Expert))]:
            out.setdefault(dr.policy, {}).update(stress.pass_rates(name, dr.rows, dr.drives))
    return out


def suite_table(rates: dict[str, dict[str, float]], names: list[str]) -> str:
    """Pass rates per policy (rows) and suite (columns), then why their drives failed, Markdown."""
    from ablate.drive.suites import why_cell

    head = ["| policy | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    lines = [*head, *(f"| {policy} | " + " | ".join(f"{m[f'closed_loop.suite.{n}.pass']:.2f}" for n in names) + " |"
                      for policy, m in rates.items())]
    lines += ["", "why the drives failed, the share of scenes by each reason (a drive can fail by several):", *head]
    lines += [f"| {policy} | " + " | ".join(why_cell(n, m.get) for n in names) + " |" for policy, m in rates.items()]
    return "\n".join(lines)


def run_metrics(model_drives: Drives, refs: list[Drives], policy: ModelPolicy | None = None) -> dict[str, float]:
    """What a run logs: its own closed_loop.*, each reference's headline as closed_loop_ref.<policy>.<metric>, and
    where the time went (scene-seconds per second; the share spent rendering and in the model)."""
    out = dict(model_drives.metrics)
    for r in refs:
        out.update({f"closed_loop_ref.{r.policy}.{m}": r.metrics[f"closed_loop.{m}"] for m in METRICS})
    driven = sum((d.step - d.now) * d.dt for d in model_drives.drives)
    out["time.closed_loop_s"] = model_drives.seconds
    out["time.closed_loop_scene_s_per_s"] = driven / max(model_drives.seconds, 1e-9)
    if policy is not None:
        out["time.closed_loop_render_frac"] = policy.render_s / max(model_drives.seconds, 1e-9)
        out["time.closed_loop_model_frac"] = policy.model_s / max(model_drives.seconds, 1e-9)
    return out


def write_rows(path: Path, sc: Scenes, all_drives: list[Drives]) -> Path:
    """One row per scene and policy: seed, kind, causes, why it ended, the rules it broke (`+`-joined: a reader
    needs no list of the rules), every metric."""
    write_csv(path, [{"policy": dr.policy, "seed": seed, "kind": kind, "causes": "+".join(causes), "ended": d.end or "",
                      "broke": "+".join(k for k in RULES if row[k]),
                      **{m: f"{row[m]:.4g}" for m in METRICS}}
                     for dr in all_drives for seed, kind, causes, d, row in zip(sc.seeds, sc.kinds, sc.causes, dr.drives, dr.rows)])
    return path


def write_csv(path: Path, rows: list[dict]) -> None:
    """Rows of one shape as a CSV with a header (the first row's keys)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["seed"])
        w.writeheader()
        w.writerows(rows)


def table(all_drives: list[Drives]) -> str:
    """The closed-loop table (Markdown): one row per policy, rates for the rules, means for the rest."""
    head = "| policy | scenes | " + " | ".join(HEADLINE) + " |"
    lines = [head, "|" + "---|" * (len(HEADLINE) + 2)]
    for dr in all_drives:
        m = dr.metrics
        lines.append(f"| {dr.policy} | {len(dr.rows)} | " + " | ".join(f"{m[f'closed_loop.{k}']:.3f}" for k in HEADLINE) + " |")
    return "\n".join(lines)


def counterfactuals(policy: ModelPolicy, world: WorldConfig, sc: Scenes, mine: Drives, cfg: ClosedLoopConfig,
                    hook: AttentionOverDrive | None, raster, stride: int) -> dict[str, float]:
    """The first closed_loop.counterfactuals driven scenes with a removable cause, driven again without it."""
    picks = [(i, c) for i, r in enumerate(sc.reference.drives) if (c := removable(r)) is not None][: cfg.counterfactuals]
    if not picks:
        return {}
    base = [mine.drives[i] for i, _ in picks]
    refs = [sc.reference.drives[i] for i, _ in picks]
    specs = [without(r.spec, kind, oid) for r, (_, (kind, oid)) in zip(refs, picks)]
    hook_cf = AttentionOverDrive(raster, stride) if hook is not None else None
    cf = run(specs, world, policy, cfg.horizon_s, cfg.track_step, cfg.batch, hook_cf, pasts=[r.spec for r in refs])
    return counterfactual_metrics(base, cf, [c for _, c in picks], refs, hook, hook_cf, raster, stride)
