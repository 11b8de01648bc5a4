"""The model-randomisation sanity check: a trained driver's maps must change once its weights are random; a map
that does not depend on the weights fails it."""

import numpy as np
import pytest
import torch

from ablate.config import load
from ablate.interpret.faithful import SANITY_MAX_RHO, rank_correlation, sanity
from ablate.models import build_model


def test_rank_correlation_per_map():
    rng = np.random.default_rng(0)
    a = rng.random((3, 4, 4))
    b = np.stack([a[0], -a[1], np.full((4, 4), 0.5)])
    assert np.allclose(rank_correlation(a, b)[:2], [1.0, -1.0]) and rank_correlation(a, b)[2] == 0.0
    assert rank_correlation(np.ones((1, 2, 2)), np.ones((1, 2, 2)))[0] == 1.0


class Fixed(torch.nn.Module):
    """A driver whose map ignores its weights: the input's own route channel, normalised (its head still learns)."""

    def __init__(self) -> None:
        super().__init__()
        self.head = torch.nn.Linear(4, 4)

    def maps(self, x: torch.Tensor) -> np.ndarray:
        m = torch.nn.functional.avg_pool2d(x[:, 4:5].float(), 8)[:, 0] + 1e-3 * torch.arange(144).reshape(12, 12)
        return (m / m.flatten(1).sum(1)[:, None, None]).numpy()


def test_a_map_independent_of_the_weights_fails_and_a_trained_driver_s_depends_on_them():
    x = torch.zeros(4, 17, 96, 96, dtype=torch.uint8)
    x[:, 4, :, 40:56] = 255
    x[:, 0] = torch.randint(0, 255, (4, 96, 96), generator=torch.Generator().manual_seed(0), dtype=torch.uint8)
    fixed = Fixed()
    got = sanity(fixed, lambda m: m.maps(x))
    assert got["test.sanity_rho"] == 1.0 and got["test.sanity_pass"] == 0.0
    app = load(["variant=B", "model/feature_net=debug"])
    torch.manual_seed(0)
    model = build_model(app.model, app.raster, app.world).eval()
    before = {k: v.clone() for k, v in model.state_dict().items()}
    from ablate.raster.channels import channel_names

    C, n = len(channel_names(app.world.past_frames)), app.raster.size_px
    inputs = torch.from_numpy(np.random.default_rng(0).integers(0, 255, (4, C, n, n), dtype=np.uint8))
    speeds = torch.full((4,), 8.0)

    def maps_of(m):
        with torch.no_grad():
            return m.eval()(inputs, speeds).attention.numpy()

    got = sanity(model, maps_of)
    stages = [k for k in got if k.startswith("test.sanity_rho.")]
    assert len(stages) >= 2 and got["test.sanity_rho"] < SANITY_MAX_RHO and got["test.sanity_pass"] == 1.0
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())  # randomised a copy, not the model


class Planted(torch.nn.Module):
    """Two planted drivers. `uses_map=False`: its map is the current objects channel weighted by nearness to the
    ego, computed without any weight, and its plan is a constant: it ignores its map. `uses_map=True`: its map is a
    learnt 1x1 mix of the objects channel and the nearness plus a learnt prior per cell (set as trained), and its
    plan reads only where the map's peak is."""

    def __init__(self, uses_map: bool) -> None:
        super().__init__()
        from ablate.raster.channels import channel_names

        self.uses_map, self.objects = uses_map, channel_names(WORLD.past_frames).index("objects_t0")
        self.mix = torch.nn.Conv2d(2, 1, 1)
        self.prior = torch.nn.Linear(1, 144)  # a learnt prior per cell of the 12 x 12 grid, flat once trained
        with torch.no_grad():
            self.mix.weight.copy_(torch.tensor([5.0, 5.0]).reshape(1, 2, 1, 1))
            self.mix.bias.zero_()
            self.prior.weight.zero_()
            self.prior.bias.zero_()

    def forward(self, x, v):
        from types import SimpleNamespace

        obj = torch.nn.functional.avg_pool2d(x[:, self.objects : self.objects + 1].float(), 8)[:, 0] / 255.0
        h = obj.shape[-1]
        rows, cols = torch.meshgrid(torch.arange(h), torch.arange(h), indexing="ij")
        near = torch.exp(-0.3 * ((rows - 0.8 * h) ** 2 + (cols - h / 2) ** 2).float().sqrt()).expand_as(obj)
        if self.uses_map:
            logits = self.mix(torch.stack([obj, near], 1))[:, 0] + self.prior(torch.ones(1, 1)).reshape(1, h, h)
            alpha = torch.softmax(logits.flatten(1), 1).reshape(obj.shape)
        else:
            m = obj * near + 1e-9
            alpha = m / m.flatten(1).sum(1)[:, None, None]
        peak = alpha.flatten(1).argmax(1).float()
        k = torch.arange(1, 11).float()
        x_m = (peak[:, None] if self.uses_map else torch.zeros_like(peak)[:, None]) * 0.1 * k
        return SimpleNamespace(attention=alpha, object_attention=None, waypoints=torch.stack([x_m, 0 * x_m], -1))


WORLD = load([]).world


@pytest.mark.slow  # 40 scenes re-simulated twice
def test_a_driver_that_ignores_its_map_fails_and_one_that_reads_its_peak_passes():
    from ablate.interpret.faithful import deletion

    app = load([])
    seeds = list(range(2_000_000, 2_000_040))
    rows, flat = deletion(Planted(uses_map=False), app.world, app.raster, seeds, 8)
    assert len(rows) >= 5 and flat["test.faithfulness_m"] == 0.0 and flat["test.faith_attended_m"] == 0.0
    rows, peak = deletion(Planted(uses_map=True), app.world, app.raster, seeds, 8)
    assert peak["test.faith_control_m"] == 0.0  # the peak stays where it was: the plan with it
    assert peak["test.faith_attended_m"] > 0.0 and peak["test.faithfulness_m"] > 0.0
    assert all(r["attended_mass"] > r["control_mass"] for r in rows)
    # and the sanity check on the same test inputs: the map that knows no weight fails it, the learnt one passes
    from ablate.data.cache import sample_record
    from ablate.interpret.artifacts import forward

    recs = [sample_record(s, app.world, app.raster)[0] for s in seeds[:16]]
    x = np.stack([r["inputs"] for r in recs])
    v = np.array([r["ego_past"][-1, 3] for r in recs], np.float32)
    assert sanity(Planted(uses_map=False), lambda m: forward(m, x, v)["attention"])["test.sanity_pass"] == 0.0
    assert sanity(Planted(uses_map=True), lambda m: forward(m, x, v)["attention"])["test.sanity_pass"] == 1.0
