"""ChauffeurNet's stress tests as named closed-loop suites: scenes of one situation each, and whether a drive of
one passed.

    nudge      a parked car intruding into the ego's lane: go round it (or wait) without touching it
    recover    a start shifted sideways towards the road's middle by world.perturb.lateral_m and turned by its
               heading_rad (either way), no other car on the road: back to the lane's centre within the horizon
    slow_car   a slower car ahead in the lane: follow it, never into it
    stop_sign  an all-way stop: a full stop at the line before going on
    red_light  a red light ahead: stop before the line, go on green

A suite's scenes are the test split's seeds from its first on, each built as the suite's scenario kind and kept
where the builder chose the suite's situation (its mode), so every policy drives the same scenes. A drive passes
when it breaks none of `PASS_RULES`, makes `MIN_PROGRESS` of the expert's progress and meets the suite's own
condition (recover: within `RECOVERED_M` of the lane's centre at the end).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:  # the config checks suite names through this module: it imports nothing of the simulation
    from ablate.world.config import WorldConfig
    from ablate.world.spec import ScenarioSpec

PASS_RULES = ("collision_at_fault", "offroad", "offroute", "red_light", "stop_sign", "crosswalk_yield", "speeding",
              "stuck")
MIN_PROGRESS = 0.8  # of the expert's progress along the route
RECOVERED_M = 0.5  # recover: this close to the lane's centre at the end of the drive
MAX_TRIES = 50  # seeds tried per scene kept, before a suite's situation is declared too rare in this world


class Driven(Protocol):
    """What a suite's verdict reads of a drive (`rollout.Drive`, which imports the config that imports this)."""

    ego: Any
    tracks: np.ndarray
    step: int


@dataclass(frozen=True)
class Suite:
    kinds: tuple[str, ...]  # the scenario kinds its scenes are built as (in turn)
    modes: tuple[str, ...] | None  # the builder's modes kept (None: any)
    what: str
    perturbed: bool = False  # started shifted and turned; built without distractor vehicles (one could be beside)


SUITES = {
    "nudge": Suite(("parked_cars",), None, "a parked car intruding into the lane"),
    "recover": Suite(("cruise", "curve"), None, "a start shifted sideways and turned", perturbed=True),
    "slow_car": Suite(("lead_vehicle",), ("steady",), "a slower car ahead in the lane"),
    "stop_sign": Suite(("stop_sign",), None, "an all-way stop"),
    "red_light": Suite(("traffic_light",), ("red",), "a red light ahead"),
}


class SuiteError(ValueError):
    """An unknown suite, or a world in which a suite's situation does not occur."""


def check(names: list[str]) -> list[str]:
    unknown = [n for n in names if n not in SUITES]
    if unknown:
        raise SuiteError(f"unknown suite {unknown[0]!r}; choose from {', '.join(SUITES)}")
    return names


def specs(name: str, world: WorldConfig, first_seed: int, n: int) -> list[ScenarioSpec]:
    """The suite's `n` scenes: seeds from `first_seed` on, built as its kinds in turn, kept where the mode fits."""
    from ablate.world.scenarios import build_spec

    suite = SUITES[check([name])[0]]
    out: list[ScenarioSpec] = []
    seed = first_seed
    build = dataclasses.replace(world, distractor_vehicles=[0, 0]) if suite.perturbed else world
    while len(out) < n:
        kind = suite.kinds[len(out) % len(suite.kinds)]
        for _ in range(MAX_TRIES):
            spec = build_spec(seed, build, kind)
            seed += 1
            if suite.modes is None or spec.mode in suite.modes:
                break
        else:
            raise SuiteError(f"suite {name}: no {kind} scene of mode {'/'.join(suite.modes or ())} in {MAX_TRIES} "
                             "seeds of this world; check world.kinds and the builder's modes")
        if suite.perturbed:  # shifted towards the road's middle (to the kerb side it would start off the road)
            sign = 1.0 if len(out) // len(suite.kinds) % 2 == 0 else -1.0
            spec = dataclasses.replace(spec, perturb=(world.perturb.lateral_m, sign * world.perturb.heading_rad))
        out.append(spec)
    return out


def failures(name: str, row: dict[str, float], drive: Driven) -> list[str]:
    """Why one judged drive (`rules.judge`'s row) failed its suite: the PASS_RULES it broke, "progress" (under
    MIN_PROGRESS of the expert's), "not_recovered" (recover: off the lane's centre at the end); [] where it passed."""
    why = [r for r in PASS_RULES if row[r]] + (["progress"] if row["progress"] < MIN_PROGRESS else [])
    if SUITES[name].perturbed:
        _, d = drive.ego.path.project(drive.tracks[0, drive.step][None, :2])
        why += [] if abs(float(d[0])) <= RECOVERED_M else ["not_recovered"]
    return why


def passed(name: str, row: dict[str, float], drive: Driven) -> bool:
    """Whether one judged drive passed its suite."""
    return not failures(name, row, drive)


def reasons(name: str) -> tuple[str, ...]:
    """What a drive of the suite can fail by (`failures`)."""
    return (*PASS_RULES, "progress", *(("not_recovered",) if SUITES[name].perturbed else ()))


def pass_rates(name: str, rows: list[dict[str, float]], drives: Sequence[Driven]) -> dict[str, float]:
    """`closed_loop.suite.<name>.pass` (the share of its scenes passed), `.scenes`, and `.fail.<reason>` for each of
    `reasons`: the share of its scenes failed by it (a drive can fail by several)."""
    why = [failures(name, r, d) for r, d in zip(rows, drives)]
    out = {f"closed_loop.suite.{name}.pass": float(np.mean([not w for w in why])),
           f"closed_loop.suite.{name}.scenes": float(len(why))}
    return out | {f"closed_loop.suite.{name}.fail.{r}": float(np.mean([r in w for w in why])) for r in reasons(name)}


def why_cell(name: str, rate: Callable[[str], float | None]) -> str:
    """A suite's reasons of failure for one policy, the commonest first ("stuck 0.40, red_light 0.30"): `rate(key)`
    is its `closed_loop.suite.<name>.fail.<reason>` (None where not logged); "–" where none was, "none" where none
    failed."""
    got = [(r, x) for r in reasons(name) if (x := rate(f"closed_loop.suite.{name}.fail.{r}")) is not None]
    if not got:
        return "–"
    return ", ".join(f"{r} {x:.2f}" for r, x in sorted(got, key=lambda rx: -rx[1]) if x > 0) or "none"
