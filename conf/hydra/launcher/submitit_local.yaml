# submitit's local executor: the SLURM code path (job folders, pickled results, resume) on this machine.
timeout_min: 240
cpus_per_task: ${trainer.threads}
name: ablate
