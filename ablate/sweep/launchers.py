"""Hydra launchers beyond one machine.

conf/hydra/launcher/{submitit_slurm,submitit_local,ray}.yaml carry only what we change; Hydra validates each
against the plugin's schema of the same name and fills in the rest (its "automatic schema matching", which
Hydra 1.3 still does and announces with a deprecation warning on every run; hydra-core is pinned below 1.4,
and that one warning is silenced here).

`RayLauncher` works around hydra-ray-launcher 1.2.2, whose launch always adds `object_store_memory` to
`ray.init`, which Ray refuses when attaching to a running cluster (fixed only on Hydra's main branch): with an
address set, it connects first without that key, and the plugin then finds Ray initialised and skips its own init.
"""

from __future__ import annotations

import warnings
from typing import Sequence

warnings.filterwarnings("ignore", message=r"(?s).*'hydra/launcher/(submitit_slurm|submitit_local|ray)' is validated "
                                          r"against ConfigStore schema with the same name")

try:
    from hydra_plugins.hydra_ray_launcher.ray_launcher import RayLauncher as _PluginRayLauncher
except ImportError:  # ray is an optional dependency: pip install -e '.[ray]'
    _PluginRayLauncher = None

if _PluginRayLauncher is not None:

    class RayLauncher(_PluginRayLauncher):
        def launch(self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int):
            import ray
            from omegaconf import OmegaConf

            init = OmegaConf.to_container(self.ray_cfg.init, resolve=True) or {}
            if init.get("address") and not ray.is_initialized():
                init.pop("object_store_memory", None)
                ray.init(**init)
            return super().launch(job_overrides, initial_job_idx)
