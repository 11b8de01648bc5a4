uri: null          # null: sqlite:///<absolute tracking.root>/mlflow.db ; or http(s)://host:port
root: runs
experiment: ablate
timeout_s: 5.0
flush_every: 200
