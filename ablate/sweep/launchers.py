"""Hydra launchers beyond one machine.

conf/hydra/launcher/{submitit_slurm,submitit_local,ray}.yaml carry only what we change; Hydra validates each
against the plugin's schema of the same name and fills in the rest (its "automatic schema matching", which
Hydra 1.3 still does and announces with a deprecation warning on every run; hydra-core is pinned below 1.4,
and that one warning is silenced here).

`hydra/launcher=local` packs jobs onto this machine's cores (`jobs_for`).

`attach_ray` works around hydra-ray-launcher 1.2.2, whose launch always adds `object_store_memory` to
`ray.init`, which Ray refuses when attaching to a running cluster (fixed only on Hydra's main branch).
"""

from __future__ import annotations

import os
import warnings
from typing import Any, cast

from omegaconf import OmegaConf

warnings.filterwarnings("ignore", message=r"(?s).*'hydra/launcher/(submitit_slurm|submitit_local|ray)' is validated "
                                          r"against ConfigStore schema with the same name")

def cores() -> int:
    """The cores this process may use (its affinity mask: a SLURM allocation or a container's share)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def jobs_for(threads: int | str) -> int:
    """How many jobs of `threads` threads each fit on this machine's cores at once (at least one)."""
    return max(1, cores() // max(1, int(threads)))


OmegaConf.register_new_resolver("ablate_jobs", jobs_for, replace=True)  # conf/hydra/launcher/local.yaml

# The jobs this process has started (ablate.train counts them): a joblib worker runs job after job and pays its
# imports once. It lives here, in a module a worker imports, because `python -m ablate.train` makes the job's own
# module __main__, whose functions joblib pickles by value, globals and all, for every job.
JOBS_IN_PROCESS = [0]


def attach_ray(config) -> None:
    """Called before the launcher starts (SweepCallback.on_multirun_start): with the Ray launcher and an address,
    connect to the cluster without object_store_memory; the plugin then sees Ray initialised and skips its init."""
    launcher = config.hydra.launcher
    if "RayLauncher" not in str(launcher.get("_target_", "")):
        return
    from omegaconf import OmegaConf

    init = cast(dict[str, Any], OmegaConf.to_container(launcher.ray.init, resolve=True) or {})
    if not init.get("address"):
        return
    import ray

    if not ray.is_initialized():
        init.pop("object_store_memory", None)
        ray.init(**init)
