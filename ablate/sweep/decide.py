"""`ablate-decide`: a study that adds seeds until its claims are decided.

    ablate-decide experiment=ablation max_seeds=12 budget_min=150
    ablate-decide experiment=ablation max_seeds=12 budget_min=150 results=docs/results.md

Round by round: train the seeds the round needs (`ablate-train -m`, the real sweep path: runs already in the store
are reused by config hash), join them to the study's results bundle (`bundle=`, default docs/results/study3), record
the look, recompute the claims (`ablate.report.claims`: Holm within each family, each claim's level spent over its
looks), and plan the next round: `seeds_per_round` more seeds, only for the configurations an undecided claim
compares. It stops when every claim is decided, at `max_seeds`, or when the next round, timed from the runs' own
wall times, would end past `budget_min`. The bundle is written after every round and, while a round trains, every
`save_every_s` with the round's finished runs (no look until the round is whole); each write is whole or not at all,
so a study killed at any point, or continued on another machine from the committed bundle, trains only what is
missing.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from ablate.config import CONF_DIR, ConfigError
from ablate.report.bundle import Bundle, export, load, save, study_note
from ablate.report.claims import ClaimsConfig, Result, load_config, markdown

log = logging.getLogger("ablate.decide")
ROOT = Path(__file__).resolve().parents[2]
CLAIMS = ROOT / "conf" / "claims" / "paper.yaml"
KEYS: dict[str, str | int | float] = {"max_seeds": 12, "budget_min": 150.0, "seeds_per_round": 3, "bundle": "docs/results/study3", "results": "",
        "root": "runs", "claims": str(CLAIMS), "any_code": "false", "save_every_s": 60.0}


class StudyError(RuntimeError):
    pass


@dataclass
class Settings:
    overrides: list[str]  # what goes to ablate-train
    max_seeds: int
    budget_min: float
    seeds_per_round: int
    bundle: Path
    results: Path | None
    root: str
    claims: Path
    any_code: bool = False  # pair runs computed by different versions of the code (a study across commits)
    save_every_s: float = 60.0  # while a round trains, its finished runs join the bundle this often (no look yet)


def parse(argv: list[str]) -> Settings:
    own: dict[str, str] = {}
    rest = []
    for a in argv:
        key, eq, value = a.partition("=")
        if eq and key in KEYS:
            own[key] = value
        elif a.startswith("-"):
            raise StudyError(f"unknown option {a}; ablate-decide takes key=value: {', '.join(KEYS)}, and ablate-train's "
                             "overrides (experiment=ablation, ...)")
        else:
            rest.append(a)
    if not any(a.startswith("experiment=") for a in rest):
        raise StudyError("give the study's sweep: experiment=ablation (or another preset of conf/experiment/)")
    bad = [a for a in rest if a.partition("=")[0] in ("variant", "seed")]
    if bad:
        raise StudyError(f"{bad[0]}: the study chooses the variants and seeds of each round itself")
    try:
        s = Settings(rest, int(own.get("max_seeds", str(KEYS["max_seeds"]))),
                     float(own.get("budget_min", str(KEYS["budget_min"]))),
                     int(own.get("seeds_per_round", str(KEYS["seeds_per_round"]))), Path(own.get("bundle", str(KEYS["bundle"]))),
                     Path(own["results"]) if own.get("results") else None, own.get("root", "runs"),
                     Path(own.get("claims", str(CLAIMS))), own.get("any_code", "false").lower() in ("true", "1", "yes"),
                     float(own.get("save_every_s", str(KEYS["save_every_s"]))))
    except ValueError as err:
        raise StudyError(f"a study setting is not a number: {err}") from None
    if s.seeds_per_round < 1 or s.max_seeds < 2 or s.budget_min <= 0 or s.save_every_s <= 0:
        raise StudyError("seeds_per_round must be >= 1, max_seeds >= 2, budget_min > 0 and save_every_s > 0")
    return s


def label_overrides(label: str) -> list[str]:
    """The overrides that train a row `label` (run_label's inverse): "B · attention=atrous trainer.steps=500" ->
    ["variant=B", "model/attention=atrous", "trainer.steps=500"]. A group is named by its last name in a label."""
    variant, _, rest = label.partition(" · ")
    groups = {p.relative_to(CONF_DIR).as_posix() for p in CONF_DIR.rglob("*") if p.is_dir() and any(p.glob("*.yaml"))}
    out = [f"variant={variant.strip()}"]
    for part in rest.split():
        k, eq, v = part.partition("=")
        if not eq:
            raise ConfigError(f"row label {label!r}: {part!r} is not key=value; a label reads `B · attention=atrous`")
        full = sorted(g for g in groups if g == k or g.rsplit("/", 1)[-1] == k)
        if len(full) > 1:
            raise ConfigError(f"row label {label!r}: {k} names the groups {', '.join(full)}; name one in full")
        out.append(f"{full[0] if full else k}={v}")
    return out


def labels(cfg: ClaimsConfig) -> list[str]:
    """The configurations the claims compare, in the order the claims first name them."""
    return list(dict.fromkeys(v for c in cfg.claims for v in (c.a, c.b)))


def plan_round(results: list[Result] | None, have: dict[str, list[int]], cfg: ClaimsConfig, max_seeds: int,
               per_round: int, looked: dict[str, list[int]] | None = None) -> dict[str, list[int]]:
    """The seeds each configuration should have after the next round: the first round gives every configuration
    max(min_seeds, per_round) seeds; later rounds add per_round seeds (up to max_seeds) to the configurations an
    undecided claim compares, counted from the seeds both had at the last look (`looked`; None: the claim's seeds),
    so that a study resumed mid-round, whose bundle already keeps some of the round's runs, plans the same round
    again. {}: nothing left to train."""
    if results is None:
        first = list(range(min(max_seeds, max(cfg.min_seeds, per_round))))
        return {v: first for v in labels(cfg)}
    want: dict[str, list[int]] = {}
    for r in results:
        if r.verdict != "inconclusive":
            continue
        n = len(r.seeds) if looked is None else len(set(looked.get(r.claim.a, [])) & set(looked.get(r.claim.b, [])))
        if n >= max_seeds:
            continue
        target = list(range(min(max_seeds, max(n + per_round, cfg.min_seeds))))
        for v in (r.claim.a, r.claim.b):
            if len(want.get(v, [])) < len(target):
                want[v] = target
    return {v: s for v, s in want.items() if set(s) - set(have.get(v, []))}


def look_of(b: Bundle) -> dict[str, list[int]]:
    return {k: sorted(v) for k, v in b.by_label().items()}


def evaluate(b: Bundle) -> list[Result] | None:
    """The study's claims over its looks so far (the bundle's own claims file, looks and max_seeds)."""
    from ablate.report.render import MixedCode, claims

    if not b.looks:
        return None
    try:
        out = claims(b)
    except MixedCode as err:
        raise StudyError(str(err)) from None
    return None if out is None else out[1]


def _train(s: Settings, jobs: dict[str, list[int]]) -> int:
    """One `ablate-train -m` per set of seeds and row settings (the variants sharing them), the variants in the
    order the claims name them (jobs' order): a round cut short keeps whole comparisons of the first claims, the
    primary family's. A row's own settings (`B · recipe=sequential_init`) go in as one-value sweeps, `choice(...)`,
    so that its runs are labelled as the row (a sweep's labels name what it sweeps)."""
    groups: dict[tuple[tuple[int, ...], tuple[str, ...]], list[str]] = {}
    for label, want in jobs.items():
        variant, *rest = label_overrides(label)
        groups.setdefault((tuple(want), tuple(rest)), []).append(variant.partition("=")[2])
    rc = 0
    for (seeds, settings), vs in groups.items():
        row = [f"{k}=choice({v})" for k, _, v in (o.partition("=") for o in settings)]
        cmd = [sys.executable, "-m", "ablate.train", "-m", *s.overrides, *row,
               f"variant={','.join(vs)}", f"seed={','.join(map(str, seeds))}", f"tracking.root={s.root}"]
        print("ablate-decide: ablate-train " + " ".join(cmd[3:]), flush=True)
        rc = max(rc, subprocess.call(cmd))
    return rc


def _keep(b: Bundle, store, before: set[str], s: Settings, stop: threading.Event) -> None:
    """While a round trains: every save_every_s, its FINISHED runs join the bundle (written whole), so that a study
    stopped mid-round (kill -9, a batch job's time limit, a lost machine) keeps them even where the store does not survive.
    No look is recorded until the round is whole."""
    from ablate import tracking

    while not stop.wait(s.save_every_s):
        try:
            fresh = export(store, [p for p in tracking.sweeps(store) if p not in before])
            done = [r for r in fresh.runs if r["status"] == "FINISHED"]
            if b.add(done, fresh.samples, only_known=True):
                save(b, s.bundle)
                print(f"ablate-decide: {len(b.finished())} finished runs kept in {s.bundle} (this round's look comes "
                      "when it is whole)", flush=True)
        except Exception as err:  # the store busy or a run half-logged: the next pass, or the round's end, takes it
            log.warning("could not keep this round's finished runs yet: %s", err)


def _go_on_from(commit: str, bundle: Path) -> str:
    """How a refused study goes on from the commit that trained its runs: into this bundle, whose copy at that
    commit is older."""
    return (f"`git worktree add ../study {commit}`, then there the same command with bundle={bundle.resolve()}, so "
            "that the new runs join this bundle")


def same_code(b: Bundle, bundle: Path) -> None:
    """Refuse, before anything trains, a study whose runs were computed by other computing code than this
    checkout's (ablate.identity.COMPUTING): its claims would refuse to pair the new rounds with the old ones
    (report.render.MixedCode), after the rounds had trained. any_code=true pairs them on purpose."""
    from ablate.identity import code_digest

    if b.study.get("any_code"):
        return
    mine, theirs = code_digest(), {r.get("code", "unknown"): r["commit"][:12] for r in b.finished()}
    if theirs and mine not in theirs:
        code, commit = sorted(theirs.items())[0]
        raise StudyError(f"the bundle {bundle}'s runs were computed by other code than this checkout's (computing "
                         f"digest {code} at commit {commit}, this checkout's {mine}): continue the study from that "
                         f"commit ({_go_on_from(commit, bundle)}), or give any_code=true to pair runs of both")


def same_config(b: Bundle, s: Settings) -> None:
    """Refuse, before anything trains, a study whose bundle's runs of a row were trained at another configuration
    than the study's overrides give that row now (a default of conf/ changed, or a key was added): its new runs could
    not join the bundle (a row pairs one configuration, Bundle.add only_known), so the study would train for nothing."""
    from ablate.config import resolved
    from ablate.identity import config_key
    from ablate.report.table import label_of

    theirs = {label_of(r): (r["config_key"], r["commit"][:12]) for r in b.finished() if r.get("config_key")}
    for label, (key, commit) in sorted(theirs.items()):
        mine = config_key(resolved([*s.overrides, *label_overrides(label)]))
        if mine != key:
            raise StudyError(f"the bundle {s.bundle}'s runs of {label} were trained at another configuration than "
                             f"`{' '.join(s.overrides)}` gives now (config key {key}, now {mine}): continue the study "
                             f"from the commit that trained them ({_go_on_from(commit, s.bundle)}), or give another "
                             "bundle=PATH for a new study")


def run(s: Settings) -> int:
    from ablate import tracking

    cfg = load_config(s.claims)
    started = time.monotonic()
    b = load(s.bundle) if (s.bundle / "runs.json").exists() else Bundle()
    study = {"overrides": s.overrides, "max_seeds": s.max_seeds, "seeds_per_round": s.seeds_per_round, "claims": str(s.claims.resolve().relative_to(ROOT))
             if s.claims.resolve().is_relative_to(ROOT) else str(s.claims)}
    if b.study and b.study.get("overrides") != s.overrides:
        raise StudyError(f"the bundle {s.bundle} belongs to the study `{' '.join(b.study['overrides'])}`; give the same "
                         "overrides to continue it, or another bundle=PATH for a new study")
    b.study = {**b.study, **study, **({"any_code": True} if s.any_code else {})}
    same_code(b, s.bundle)
    same_config(b, s)
    store = tracking.open_store(tracking.TrackingConfig(root=s.root))
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    results = evaluate(b)
    while True:
        have = look_of(b)
        target = plan_round(results, have, cfg, s.max_seeds, s.seeds_per_round, b.looks[-1] if b.looks else None)
        jobs = {v: sorted(set(seeds) - set(have.get(v, []))) for v, seeds in target.items()}
        jobs = {v: seeds for v, seeds in jobs.items() if seeds}
        if not jobs and b.looks and have != b.looks[-1]:  # the round's runs were all kept, its look not yet taken
            b.looks.append(have)
            save(b, s.bundle)
            results = evaluate(b)
            continue
        if not jobs:
            why = "every claim is decided" if results and all(r.verdict != "inconclusive" for r in results) else \
                f"the undecided claims have max_seeds={s.max_seeds} seeds"
            print(f"ablate-decide: stop: {why}")
            break
        minutes = b.cpu_minutes()
        estimate = sum(minutes.get(v, 0.0) * len(seeds) for v, seeds in jobs.items()) / cores
        elapsed = (time.monotonic() - started) / 60
        if minutes and elapsed + estimate > s.budget_min:
            print(f"ablate-decide: stop: the next round ({sum(map(len, jobs.values()))} runs, ≈ {estimate:.0f} min on "
                  f"{cores} cores) would end at ≈ {elapsed + estimate:.0f} min, past budget_min={s.budget_min:g}")
            break
        print(f"ablate-decide: round {len(b.looks) + 1}: " + "; ".join(f"{v} seeds {','.join(map(str, x))}"
                                                                       for v, x in sorted(jobs.items())), flush=True)
        before, had = set(tracking.sweeps(store)), len(b.finished())
        stop = threading.Event()
        keeper = threading.Thread(target=_keep, args=(b, store, before, s, stop), daemon=True)
        keeper.start()
        try:
            rc = _train(s, jobs)
        finally:
            stop.set()
            keeper.join()
        new = [p for p in tracking.sweeps(store) if p not in before]
        fresh = export(store, new)
        b.add(fresh.runs, fresh.samples, only_known=True)
        joined = len(b.finished()) - had  # this round's, the ones kept while it trained included
        look = look_of(b)
        if not b.looks or look != b.looks[-1]:
            b.looks.append(look)
        save(b, s.bundle)
        print(f"ablate-decide: {joined} runs joined the bundle {s.bundle} (ablate-train exit {rc})", flush=True)
        if not joined and look == have:
            raise StudyError(f"the round trained nothing new (ablate-train exited {rc}); see its report above")
        results = evaluate(b)
        if results is not None:
            print(markdown(results, cfg, study_note(b)), flush=True)
    if s.results is not None:
        from ablate.report.docs import write_results_bundle

        write_results_bundle(b, s.bundle, s.results, store)
    decided = sum(r.verdict in ("holds", "contradicted") for r in results or [])
    print(f"ablate-decide: {decided} of {len(results or [])} claims decided, {len(b.finished())} runs, "
          f"{(time.monotonic() - started) / 60:.1f} min; bundle {s.bundle}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if args and args[0] in ("-h", "--help"):
        print(__doc__)
        print("settings (key=value): " + ", ".join(f"{k} (default {v})" for k, v in KEYS.items() if k != "claims"))
        return 0
    from ablate.tracking import TrackingError

    try:
        return run(parse(args))
    except (StudyError, TrackingError, ValueError, FileNotFoundError) as err:
        print(f"ablate-decide: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
