"""Closed-loop evaluation: drive a policy in the world (rollout), judge the drive (rules), `ablate-drive`."""
