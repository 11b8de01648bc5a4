# Jobs packed onto this machine's cores: joblib with n_jobs = cores // trainer.threads, each job on
# trainer.threads threads (two 1-thread jobs train more samples per second than one 2-thread job on
# small convolutions: benchmarks/models.py measures it). The sweep's data is built once before they start.
defaults:
  - joblib
n_jobs: ${ablate_jobs:${trainer.threads}}
