"""What several test modules share: the engines (services), the browser, the world's invariants, a training run
of ablate-train on a tiny config (train), fake model inputs (models). `tests/` is on the path through its conftest."""
