# Ray (hydra-ray-launcher, pip install -e '.[ray]'): `hydra/launcher=ray` starts Ray on this machine;
# `hydra.launcher.ray.init.address=HEAD:6379` (or auto) attaches to a running cluster (ablate/sweep/launchers.py
# works around 1.2.2's attach bug).
ray:
  init:
    address: null
  remote:
    num_cpus: ${trainer.threads}
