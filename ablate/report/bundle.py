"""Results that outlive the store: a compact bundle of a study's runs, small enough to commit.

A bundle is a folder of three files:
- `runs.json`: every run's identity (variant, component choices, seed, config hash, config key = the config less
  its seed, the commit that computed it), its status, its logged times and threads, the machine that trained it
  (CPU, GPU, torch: ablate.identity.machine), and its final metrics;
- `samples.npz`: each finished run's per-sample test metrics (one-dimensional arrays, with the scene seeds the
  claims pair on), named `<config hash>/<metric>`;
- `study.json`: a study's looks (the seeds each configuration had at each look) and its settings, when the bundle
  is a study's (`ablate-decide`), and the sweeps its runs came from (each run's `parent`: the command line and
  commit its parent run recorded), which the one-change tables name their rows and sources by.

The table, the claims and docs/results.md compute from a bundle alone (`ablate-report --bundle`), or from a bundle
plus a store: a store's run joins only under its label's configuration (the config key the bundle has for that
label), and never replaces a run the bundle has. Files are written beside their place and renamed: a bundle is whole or the old one.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ablate.fs import atomic_write
from ablate.report.table import label_of

VERSION = 1


@dataclass
class Bundle:
    runs: list[dict] = field(default_factory=list)  # records (ablate.report.table.sweep_records) + identity, times
    samples: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)  # config hash -> per-sample metrics
    looks: list[dict[str, list[int]]] = field(default_factory=list)
    study: dict = field(default_factory=dict)
    sweeps: dict[str, dict[str, str]] = field(default_factory=dict)  # parent run id -> its overrides and commit

    def finished(self) -> list[dict]:
        return [r for r in self.runs if r["status"] == "FINISHED"]

    def add(self, runs: list[dict], samples: dict[str, dict[str, np.ndarray]], only_known: bool = False) -> int:
        """Join runs (and their samples) not yet here: a FINISHED run of a config hash the bundle lacks, or one
        that replaces an unfinished record of it. only_known: a run whose label the bundle has joins only with that
        label's configuration (config key): other code or another schema, under the same name, stays out.
        -> how many joined."""
        known = {label_of(r): r["config_key"] for r in self.runs}
        have = {r["config_hash"]: r for r in self.runs}
        added = 0
        for r in runs:
            if only_known and known.setdefault(label_of(r), r["config_key"]) != r["config_key"]:
                continue
            old = have.get(r["config_hash"])
            if old is not None and old["status"] == "FINISHED" and r["status"] == "FINISHED" \
                    and r["config_hash"] not in self.samples and r["config_hash"] in samples:  # kept before its samples could be read
                self.samples[r["config_hash"]] = samples[r["config_hash"]]
                added += 1
                continue
            if old is not None and (old["status"] == "FINISHED" or r["status"] != "FINISHED"):
                continue
            if old is not None:
                self.runs.remove(old)
            self.runs.append(r)
            have[r["config_hash"]] = r
            if r["config_hash"] in samples:
                self.samples[r["config_hash"]] = samples[r["config_hash"]]
            added += 1
        return added

    def held(self, runs: list[dict]) -> list[tuple[dict, dict]]:
        """The finished runs that `add` leaves out because the bundle holds another finished run of their config
        hash (the same configuration, trained again: at other code, or into another store), each with that run."""
        have = {r["config_hash"]: r for r in self.finished()}
        return [(r, have[r["config_hash"]]) for r in runs if r["status"] == "FINISHED" and r["config_hash"] in have
                and have[r["config_hash"]]["run_id"] != r["run_id"]]

    def by_label(self) -> dict[str, dict[int, dict[str, np.ndarray]]]:
        """label -> seed -> per-sample metrics, for the claims; two configurations under one label refuse."""
        out: dict[str, dict[int, dict[str, np.ndarray]]] = {}
        keys: dict[str, str] = {}
        for r in self.finished():
            if r["config_hash"] not in self.samples or r["seed"] is None:
                continue
            label = label_of(r)
            if keys.setdefault(label, r["config_key"]) != r["config_key"]:
                raise ValueError(f"results bundle: two configurations are labelled {label} (config keys "
                                 f"{keys[label]} and {r['config_key']}); the claims pair one configuration per label")
            out.setdefault(label, {})[int(r["seed"])] = self.samples[r["config_hash"]]
        return out

    def cpu_minutes(self) -> dict[str, float]:
        """The mean CPU-minutes (wall time x threads) of one finished run per label."""
        per: dict[str, list[float]] = {}
        for r in self.finished():
            per.setdefault(label_of(r), []).append((r["end_ms"] - r["start_ms"]) / 60000 * r["threads"])
        return {k: float(np.mean(v)) for k, v in per.items()}


def machines(runs: list[dict]) -> str:
    """A sentence of the machines that trained these runs, with how many each ("" where none is recorded): the
    same configuration and code can round differently on another CPU, so a table pooled from several says so."""
    known: dict[str, int] = {}
    for r in runs:
        if r.get("machine", "unknown") != "unknown":
            known[r["machine"]] = known.get(r["machine"], 0) + 1
    if not known:
        return ""
    rest = len(runs) - sum(known.values())
    return ("Trained on " + ", ".join(f"`{m}` ({n} run{'s' * (n != 1)})" for m, n in sorted(known.items()))
            + (f"; {rest} run{'s' * (rest != 1)} from before the machine was recorded" if rest else "") + ".")


def study_note(b: Bundle) -> str:
    if not b.study:
        return ""
    if not b.looks:
        return " No look of the study is recorded yet (its first round is not complete): one look at the seeds there are."
    ns = [sorted({len(s) for s in look.values()}) for look in b.looks]
    last = b.looks[-1]
    since = sorted(f"{label_of(r)} {r['seed']}" for r in b.finished()
                   if r["seed"] is not None and int(r["seed"]) not in last.get(label_of(r), ()))
    return (f" A study of {len(b.looks)} look(s) (seeds per configuration at each: "
            f"{'; '.join('/'.join(map(str, n)) for n in ns)}; max_seeds {b.study.get('max_seeds')}): each claim's "
            "level spent over its looks."
            + (f" {len(since)} run(s) since the last look ({', '.join(since)}): in the effects and intervals, not "
               "yet in a verdict, which waits for their round to finish (`ablate-decide` with the same bundle "
               "goes on with it)." if since else ""))


def save(b: Bundle, folder: Path) -> None:
    folder = Path(folder)
    buf = io.BytesIO()
    arrays = {f"{h}/{k}": v for h, x in sorted(b.samples.items()) for k, v in sorted(x.items())}
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]  # numpy types **kwds as allow_pickle
    atomic_write(folder / "samples.npz", buf.getbuffer())
    runs = sorted(b.runs, key=lambda r: (r["variant"], r["seed"] is None, int(r["seed"] or 0), r["config_hash"]))
    atomic_write(folder / "runs.json", (json.dumps({"version": VERSION, "runs": runs}, indent=1, sort_keys=True)
                                       + "\n").encode())
    atomic_write(folder / "study.json", (json.dumps({"version": VERSION, "looks": b.looks, "study": b.study,
                                                     "sweeps": [{"parent": p, **x} for p, x in b.sweeps.items()]},  # in order
                                                    indent=1, sort_keys=True) + "\n").encode())


def load(folder: Path) -> Bundle:
    folder = Path(folder)
    if not (folder / "runs.json").exists():
        raise FileNotFoundError(f"{folder} is not a results bundle (no runs.json); export one with "
                                "`ablate-report --export-bundle PATH` or run `ablate-decide`")
    try:
        runs = json.loads((folder / "runs.json").read_text())
        study = json.loads((folder / "study.json").read_text()) if (folder / "study.json").exists() else {}
        samples: dict[str, dict[str, np.ndarray]] = {}
        with np.load(folder / "samples.npz", allow_pickle=False) as z:
            for name in z.files:
                h, _, k = name.partition("/")
                samples.setdefault(h, {})[k] = z[name]
    except (OSError, ValueError, KeyError) as err:
        raise ValueError(f"the results bundle {folder} is unreadable ({err.__class__.__name__}: {err}); restore it "
                         "from git (`git checkout -- {folder}`)") from None
    if runs.get("version") != VERSION:
        raise ValueError(f"the results bundle {folder} has version {runs.get('version')}, this ablate reads {VERSION}")
    return Bundle(runs["runs"], samples, study.get("looks", []), study.get("study", {}),
                  {x["parent"]: {k: v for k, v in x.items() if k != "parent"} for x in study.get("sweeps", [])})


def per_sample(x: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """What a bundle keeps of a run's per-sample arrays: the one-dimensional ones (per-step arrays stay in the
    store) and the few attention maps kept for their stability across seeds (`attention_map`)."""
    return {k: v for k, v in x.items() if v.ndim == 1 or k == "attention_map"}


def export(store, parents: list[str], samples: bool = True) -> Bundle:
    """The finished and unfinished children of the sweeps `parents`, each as the run that computed it (a reused
    child points at its source) with its final metrics, and its per-sample test metrics unless `samples` is False
    (the one-change tables read final validation metrics only)."""
    from omegaconf import OmegaConf

    from ablate import tracking
    from ablate.config import container
    from ablate.identity import config_hash, config_key
    from ablate.report.samples import read_samples
    from ablate.report.table import sweep_records

    b = Bundle()
    for parent in parents:
        run = tracking.get_run(store, parent)
        b.sweeps[parent] = {"overrides": run.tags.get("ablate.overrides", ""),
                            "commit": run.tags.get("ablate.git_commit", "?")}
        runs, per = [], {}
        for rec in sweep_records(store, parent):
            src = tracking.run_source(store, rec["source_id"])
            tags = src["tags"]
            tagged = tags.get("ablate.config_hash") or rec["tags"].get("ablate.config_hash", "")
            chash = tagged or rec["source_id"]  # a run without the tag is a configuration of its own
            key = tags.get("ablate.config_key")
            if key is None:  # a run from before the tag: from its logged config
                text = tracking.run_text(store, rec["source_id"], "config.yaml")
                resolved = container(OmegaConf.create(text)) if text else None
                if resolved is not None and tagged and config_hash(resolved) != tagged:
                    raise ValueError(f"run {rec['source_id']}'s config.yaml does not hash to its ablate.config_hash")
                key = config_key(resolved) if resolved is not None else tagged
            r = {**{k: rec[k] for k in ("name", "variant", "status", "error")}, "label": label_of(rec),
                 "metrics": src["metrics"], "parent": parent,
                 "seed": None if rec["seed"] is None else int(rec["seed"]), "run_id": rec["source_id"],
                 "source_id": rec["source_id"], "config_hash": chash, "config_key": key,
                 "commit": tags.get("ablate.git_commit", "unknown"), "code": tracking.run_code(tags) or "unknown",
                 "data_source": tags.get("ablate.data_source", "world"),
                 "machine": tags.get("ablate.job.machine", "unknown"),
                 "choices": {k.removeprefix("ablate.choice."): v for k, v in tags.items() if k.startswith("ablate.choice.")},
                 "start_ms": src["start_ms"], "end_ms": src["end_ms"], "threads": src["threads"]}
            if r["status"] == "FINISHED" and samples:
                x = read_samples(store, rec["source_id"])
                if x is not None:
                    per[chash] = per_sample(x)
            runs.append(r)
        b.add(runs, per)
    return b
