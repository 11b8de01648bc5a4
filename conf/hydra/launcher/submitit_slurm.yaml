# SLURM through submitit (hydra-submitit-launcher): `ablate-train -m hydra/launcher=submitit_slurm
# hydra.launcher.partition=gpu hydra.launcher.gpus_per_node=1 variant=A,B,C,D,E,F seed=0,1,2`.
# A preempted job (SLURM sends SIGUSR2 signal_delay_s before the end), a timed-out one (up to max_num_timeout
# times) or one restarted by `scontrol requeue` runs the task again; the task finds its MLflow run id and
# training snapshot in its job folder (hydra.sweep.dir/<job>) and resumes the same run from the snapshot.
timeout_min: 240
cpus_per_task: ${trainer.threads}
mem_gb: null
name: ablate
partition: null
signal_delay_s: 120
max_num_timeout: 3          # the plugin's default 0 never requeues a timed-out job
array_parallelism: 64       # jobs of the sweep running at once
setup: null                 # shell lines run before each job (module load ..., source .venv/bin/activate)
