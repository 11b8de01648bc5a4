# Ray (hydra-ray-launcher, pip install -e '.[ray]'): `hydra/launcher=ray` starts Ray on this machine;
# `hydra.launcher.ray.init.address=HEAD:6379` (or auto) attaches to a running cluster (see ablate/sweep/launchers.py
# for the 1.2.2 attach workaround).
_target_: ablate.sweep.launchers.RayLauncher
ray:
  init:
    address: null
  remote:
    num_cpus: ${trainer.threads}
