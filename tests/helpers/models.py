"""Fake model inputs and a small model config."""

import torch

SMALL = ("model/feature_net=debug", "model.agent_hidden=8", "model.attention_hidden=8", "model.z_dim=8")
DEBUG_D = 8  # conf/model/feature_net/debug.yaml: out_channels


def fake_batch(n=2, size=96, seed=0):
    g = torch.Generator().manual_seed(seed)
    t = torch.zeros(n, 22, size, size, dtype=torch.uint8)
    t[:, 0, 20:90, 30:66] = 255  # drivable
    t[:, 1, 30:40, 44:52] = 255  # cause
    for k in range(10):
        t[:, 2 + k, 70 - 3 * k : 78 - 3 * k, 45:50] = 255  # ego boxes moving up
        t[:, 12 + k, 20:28, 60:64] = 255  # an object
    fut = torch.zeros(n, 10, 4)
    fut[..., 0] = torch.arange(1, 11) * 1.5
    fut[..., 3] = 7.5
    past = torch.zeros(n, 5, 4)
    past[..., 0] = torch.arange(-4, 1) * 1.5
    past[..., 3] = 7.5
    return {"inputs": torch.randint(0, 256, (n, 17, size, size), generator=g, dtype=torch.uint8), "targets": t,
            "ego_future": fut, "ego_past": past}
