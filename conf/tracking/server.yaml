# A shared MLflow tracking server (started with `make server`: PostgreSQL store, artifacts in a folder or bucket).
# Jobs on other nodes log over HTTP with short, bounded retries; a sweep refuses to start if it is unreachable.
uri: ${oc.env:ABLATE_TRACKING_URI,http://127.0.0.1:5000}
root: runs            # local files only: reports are written under runs/reports/
experiment: ablate
timeout_s: 10.0
flush_every: 500
stale_after_s: 3600.0   # a RUNNING run of another host with no heartbeat for this long is an orphan (ended KILLED)
