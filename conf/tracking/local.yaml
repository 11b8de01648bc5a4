uri: null          # null: sqlite:///<absolute tracking.root>/mlflow.db ; or http(s)://host:port
root: runs
experiment: ablate
timeout_s: 5.0
flush_every: 200
stale_after_s: 3600.0   # a RUNNING run of another host with no heartbeat for this long is an orphan (ended KILLED)
