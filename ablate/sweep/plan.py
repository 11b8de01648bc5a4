"""What a job does, decided from facts alone (no MLflow here): resume its own run, skip, reuse another run's
result, or train a new run. `ablate.train.run_job` gathers the facts and carries the decision out.

A job folder names the run it started (`mlflow_run_id`). A requeued or restarted job resumes that run, but only
when the run is this job's: the same config hash, the same sweep parent, and no live process owning it. A
reused folder with another config, another sweep's run, or a run some live process still trains gets a new run
instead, so two trainings never mix in one run.
"""

from __future__ import annotations

from dataclasses import dataclass

from ablate.identity import Finished, Prior


@dataclass(frozen=True)
class Resume:
    run_id: str


@dataclass(frozen=True)
class Skip:
    run_id: str  # this job's own run finished already


@dataclass(frozen=True)
class Reuse:
    run_id: str  # another FINISHED run with this config: the sweep's report points at it


@dataclass(frozen=True)
class Train:
    why: str = ""  # why an earlier run of this folder is not resumed, if there was one


@dataclass(frozen=True)
class Refuse:
    why: str  # resuming would mix two versions of the code in one run


Plan = Resume | Skip | Reuse | Train | Refuse


def plan_job(config_hash: str, parent: str | None, force: bool, prior: Prior | None, finished: Finished | None,
             code: str = "", resume_any: bool = False, reuse_any: bool = True) -> Plan:
    """prior: the run the job folder names (None: none, or not in this store); finished: a FINISHED, trained run
    with the same config hash anywhere in the experiment (None: none); code: this code's digest. A run of other
    code is resumed only with resume_any, reused only with reuse_any."""
    why = ""
    if prior is not None:
        if prior.config_hash != config_hash:
            why = f"run {prior.run_id} in this job's folder has another config (hash {prior.config_hash})"
        elif prior.parent != parent:
            why = f"run {prior.run_id} in this job's folder belongs to another sweep ({prior.parent})"
        elif prior.status == "FINISHED":
            return Skip(prior.run_id)
        elif prior.owner_alive:
            why = f"run {prior.run_id} in this job's folder is still trained by a live process"
        elif prior.code != code and not resume_any:
            return Refuse(f"run {prior.run_id} was started by other code (digest {prior.code or 'unknown'}, this is "
                          f"{code}): resuming would mix the two in one run; resume=any_code continues it (both commits "
                          "are recorded), force=true starts it over")
        else:
            return Resume(prior.run_id)
    if finished is not None and not force:
        if finished.code == code or reuse_any:
            return Reuse(finished.run_id)
        why = why or (f"the FINISHED run {finished.run_id} of this config was computed by other code (digest "
                      f"{finished.code or 'unknown'}); reuse=any_code would reuse it")
    return Train(why)
