"""Variants A-F and their components: shapes, normalisation, gradients, presets, bad combinations."""

import math

import pytest
import torch

from ablate.config import VARIANTS, model_config
from ablate.losses import targets, total
from ablate.models import ModelConfig, build_model
from ablate.models.bottleneck import POOLING
from ablate.models.build import check_compatible
from ablate.nn import ATTENTION, POSENC, fourier_basis, spatial_softmax
from ablate.raster import RasterConfig
from ablate.recipe import LossWeights
from ablate.world import WorldConfig
from helpers.models import DEBUG_D, SMALL, fake_batch  # noqa: E402


def model(name, *overrides):
    torch.manual_seed(0)
    return build_model(model_config(name, *SMALL, *overrides), RasterConfig(), WorldConfig())


@pytest.mark.parametrize("name", VARIANTS)
def test_output_shapes_and_normalisation(name):
    m = model(name)
    b = fake_batch()
    out = m(b["inputs"], b["ego_past"][:, -1, 3])
    h = w = 96 // 4  # the debug FeatureNet's stride
    assert out.waypoint_logits.shape == (2, 10, h, w) and out.offset.shape == (2, 10, 2, h, w)
    assert out.waypoints.shape == (2, 10, 2) and out.headings.shape == (2, 10) and out.speeds.shape == (2, 10)
    heat = torch.softmax(out.waypoint_logits.flatten(2), -1)
    assert torch.allclose(heat.sum(-1), torch.ones(2, 10))
    for alpha in (out.attention, out.object_attention):
        if alpha is not None:
            assert alpha.shape == (2, h, w) and torch.allclose(alpha.sum((1, 2)), torch.ones(2), atol=1e-5)
    m.eval()
    again = m(b["inputs"], b["ego_past"][:, -1, 3])
    assert type(again) is type(out) and again.waypoints.shape == out.waypoints.shape  # one output type in every mode


@pytest.mark.parametrize("name", VARIANTS)
def test_every_parameter_receives_a_gradient(name):
    m = model(name)
    batch = fake_batch()
    out = m(batch["inputs"], batch["ego_past"][:, -1, 3])
    loss, _ = total(out, targets(batch, m.grid, m.steps), LossWeights(entropy=0.1))
    loss.backward()
    dead = [n for n, p in m.named_parameters() if p.grad is None or not torch.isfinite(p.grad).all() or p.grad.abs().sum() == 0]
    assert not dead, dead


@pytest.mark.slow  # seconds: the fast tier stays under two minutes
def test_presets_hold_the_papers_modules():
    """conf/variant/ against the paper's Fig. 6 table."""
    assert VARIANTS == ("A", "B", "C", "D", "E", "F")
    cfg = {n: model_config(n) for n in VARIANTS}
    assert [cfg[n].attention for n in VARIANTS] == ["none", "mlp", "mlp", "mlp", "atrous", "atrous"]
    assert [cfg[n].bottleneck for n in VARIANTS] == ["none", "none"] + ["bottleneck"] * 4
    assert [cfg[n].perception for n in VARIANTS] == ["none"] * 3 + ["rnn"] * 3
    assert [cfg[n].posenc for n in VARIANTS] == ["none"] * 5 + ["fourier"]
    mods = {n: {k for k, _ in model(n).named_children()} for n in VARIANTS}
    assert mods["A"] == {"features", "agent"}
    assert mods["B"] == {"features", "attention", "agent"}
    assert mods["C"] == {"features", "attention", "bottleneck", "agent"}
    assert mods["D"] == mods["C"] | {"object_features", "object_attention", "perception_rnn"}
    assert model("F").bottleneck.posenc.channels == DEBUG_D and model("E").bottleneck.posenc.channels == 0
    assert type(model("E").attention.logits).__name__ == "AtrousLogits"


def one_step(m) -> list[str]:
    """One training step of a driver on a fake batch: the parameters that got no gradient (none should)."""
    batch = fake_batch()
    opt = torch.optim.Adam(m.parameters(), 1e-3)
    out = m(batch["inputs"], batch["ego_past"][:, -1, 3])
    loss = total(out, targets(batch, m.grid, m.steps), LossWeights())[0]
    loss.backward()
    assert torch.isfinite(loss)
    # dead: no gradient, or one at float noise (a bias before a softmax that is blind to it sums to ~1e-9, not 0)
    dead = [n for n, p in m.named_parameters() if p.grad is None or p.grad.abs().max() < 1e-7]
    opt.step()
    return dead


# every registry entry, built into a driver and trained a step: a kind added to a registry is tested here for free
@pytest.mark.parametrize("pooling", POOLING.names())
def test_every_pooling_kind_trains_every_parameter(pooling):
    m = model("F", f"model.pooling={pooling}")
    assert type(m.bottleneck.pool) is type(POOLING.build(pooling))
    assert one_step(m) == []


@pytest.mark.parametrize("kind", [k for k in ATTENTION.names() if k != "none"])
def test_every_attention_kind_trains_every_parameter_in_both_branches(kind):
    m = model("F", f"model.attention={kind}", f"model.object_attention={kind}")
    assert one_step(m) == []


@pytest.mark.parametrize("kind", POSENC.names())
def test_every_positional_encoding_trains_every_parameter(kind):
    assert one_step(model("F", f"model.posenc={kind}")) == []


@pytest.mark.parametrize(("group", "registry"), [("attention", ATTENTION), ("posenc", POSENC)])
def test_each_registry_entry_has_its_conf_file_and_each_file_an_entry(group, registry):
    """conf/model/<group>/<name>.yaml selects `<group>: <name>`, and the names are the registry's."""
    import yaml

    from ablate.config import CONF_DIR

    files = {p.stem: yaml.safe_load(p.read_text()) for p in (CONF_DIR / "model" / group).glob("*.yaml")}
    assert sorted(files) == sorted(registry.names())
    assert all(v[group] == name for name, v in files.items())


def test_the_bottleneck_files_choose_registered_poolings():
    import yaml

    from ablate.config import CONF_DIR

    chosen = {yaml.safe_load(p.read_text()).get("pooling") for p in (CONF_DIR / "model" / "bottleneck").glob("*.yaml")}
    assert chosen - {None} <= set(POOLING.names()) and chosen - {None}


@pytest.mark.slow
def test_parameter_counts_grow_as_components_are_added():
    counts = [sum(p.numel() for p in model(n).parameters()) for n in VARIANTS]
    assert counts == sorted(counts) and len(set(counts)) == len(counts), counts


@pytest.mark.parametrize("kind", [k for k in ATTENTION.names() if k != "none"])
def test_attention_kinds_softmax_over_the_whole_grid(kind):
    att = ATTENTION.build(kind, 8, 8)
    alpha = att(torch.randn(3, 8, 6, 5))
    assert alpha.shape == (3, 6, 5)
    assert torch.allclose(alpha.sum((1, 2)), torch.ones(3), atol=1e-5)


def test_spatial_softmax_is_not_over_one_axis():
    logits = torch.zeros(1, 4, 4)
    logits[0, 1, 2] = 10.0
    a = spatial_softmax(logits)
    assert torch.isclose(a.sum(), torch.tensor(1.0))
    assert a[0, 1, 2] > 0.99 and a[0, :, 0].sum() < 0.01  # a per-row softmax would give each row mass 1


def test_positional_encoding_follows_the_formula():
    d, h, w = 8, 5, 7
    v = fourier_basis(h, w, d)
    assert v.shape == (d, h, w)
    for j in range(d // 4):
        f = 1000.0 ** (4 * j / d)
        for y, x in ((0, 0), (3, 6), (4, 2)):
            assert math.isclose(v[j, y, x], math.sin(x / f), abs_tol=1e-6)
            assert math.isclose(v[d // 4 + j, y, x], math.cos(x / f), abs_tol=1e-6)
            assert math.isclose(v[d // 2 + j, y, x], math.sin(y / f), abs_tol=1e-6)
            assert math.isclose(v[3 * d // 4 + j, y, x], math.cos(y / f), abs_tol=1e-6)
    with pytest.raises(ValueError, match="multiple of 4"):
        fourier_basis(2, 2, 6)


def test_grid_round_trip():
    m = model("A")
    xy = torch.tensor([[[3.3, -1.2], [10.0, 0.0], [25.7, 4.4]]])
    cell, off = m.grid.to_cells(xy)
    assert torch.allclose(m.grid.to_metres(cell, off), xy, atol=1e-5)
    assert (off.abs() <= 0.5).all()


@pytest.mark.parametrize("kw, message", [
    ({"posenc": "fourier"}, "model.posenc encodes positions for the bottleneck"),
    ({"bottleneck": "bottleneck"}, "model.bottleneck needs an attention kind"),
    ({"attention": "global"}, "model.attention: unknown attention kind 'global'; valid: none, mlp, local, atrous"),
    ({"pooling": "median"}, "model.pooling: unknown pooling 'median'; valid: mean, sum, weighted, max"),
    ({"posenc": "learned", "attention": "mlp", "bottleneck": "bottleneck"}, "model.posenc: unknown positional encoding"),
    ({"perception": "rnn"}, "model.perception feeds A_O into the bottleneck branch"),
    ({"rnn_kernel": 2}, "model.rnn_kernel must be an odd size"),
])
def test_impossible_combinations_are_refused(kw, message):
    """Combinations fail as the config is made; unregistered names where the model layer checks it."""
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        check_compatible(ModelConfig(**kw), RasterConfig())


def test_build_refuses_what_the_raster_cannot_give():
    with pytest.raises(ValueError, match="stride 8 does not divide raster.size_px 100"):
        build_model(ModelConfig(feature_net={"stride": 8}), RasterConfig(size_px=100), WorldConfig())
    no_objects = RasterConfig(groups={"dense": ["roadmap", "route"]})
    with pytest.raises(ValueError, match="model.perception=rnn needs its object channels"):
        build_model(model_config("D"), no_objects, WorldConfig())
    with pytest.raises(ValueError, match="channel group 'lidar' is not defined"):
        build_model(ModelConfig(bottleneck_input="lidar"), RasterConfig(), WorldConfig())


def _weights(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


def _same(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    wa, wb = _weights(a), _weights(b)
    return wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)


@pytest.mark.slow
def test_variants_of_one_seed_share_the_initial_weights_of_the_parts_they_share():
    """Common random numbers: a component's initial weights depend on (seed, its name) alone. A and B share
    FeatureNet and AgentRNN (same shapes) although B builds an attention MLP between them; D and E share their
    perception branch and F_S; another seed gives other weights; model.init=sequential is the old single stream,
    in which B's AgentRNN differs from A's because the attention consumed random numbers first."""
    build = lambda name, seed, *o: build_model(model_config(name, *SMALL, *o), RasterConfig(), WorldConfig(), seed)
    a, b, c = build("A", 0), build("B", 0), build("A", 1)
    assert _same(a.features, b.features) and _same(a.agent, b.agent)
    assert not _same(a.features, c.features) and not _same(a.agent, c.agent)
    d, e = build("D", 0), build("E", 0)
    assert _same(d.object_features, e.object_features) and _same(d.perception_rnn, e.perception_rnn)
    assert _same(d.bottleneck.dense, e.bottleneck.dense) and _same(d.features, a.features)
    torch.manual_seed(0)
    a_seq = build("A", 0, "model.init=sequential")
    torch.manual_seed(0)
    b_seq = build("B", 0, "model.init=sequential")
    assert _same(a_seq.features, b_seq.features) and not _same(a_seq.agent, b_seq.agent)
    torch.manual_seed(123)
    assert _same(build("A", 0).agent, a.agent)  # the global stream does not reach a per-component init


def test_variants_of_one_seed_see_the_same_batches_in_the_same_order():
    from ablate.data.batches import Batches

    class Tiny(torch.utils.data.Dataset):
        def __len__(self):
            return 32

        def __getitem__(self, i):
            return {"i": torch.tensor(i)}

    order = lambda seed: [next(bs)["i"].tolist() for bs in [Batches(Tiny(), 4, torch.Generator().manual_seed(seed))]
                          for _ in range(12)]
    assert order(0) == order(0) != order(1)
