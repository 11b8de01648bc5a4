"""A broken conf/ is named in one line: the file, line and column of a YAML error; an empty group file; a group
file without the `# @package` header its siblings have."""

import shutil

import pytest

import ablate.config as config
from helpers.models import fake_batch


@pytest.fixture
def conf(tmp_path, monkeypatch):
    root = tmp_path / "conf"
    shutil.copytree(config.CONF_DIR, root)
    monkeypatch.setattr(config, "CONF_DIR", root)
    return root


def test_a_yaml_syntax_error_names_the_file_line_and_column(conf):
    (conf / "trainer" / "smoke.yaml").write_text("steps: 40\nbatch_size: [8\nthreads: 1\n")
    with pytest.raises(config.ConfigError, match=r"trainer/smoke.yaml, line 3, column 8: expected ',' or '\]'"):
        config.load(["trainer=smoke"])


def test_an_empty_group_file_is_named(conf):
    (conf / "model" / "attention" / "mlp.yaml").write_text("")
    with pytest.raises(config.ConfigError, match=r"model/attention/mlp.yaml is empty"):
        config.load(["model/attention=mlp"])


def test_a_missing_package_header_is_named_with_the_fix(conf):
    (conf / "model" / "attention" / "local.yaml").write_text("attention: local\n")
    with pytest.raises(config.ConfigError, match=r"local.yaml has no `# @package model` header .* land under "
                                                 r"model.attention; add the header"):
        config.load(["model/attention=local"])


# What each preset trains on: a GPU preset that fell back to the CPU default trained there without a word.
TRAINERS = {"cpu": ("cpu", "32"), "smoke": ("cpu", "32"), "gpu": ("auto", "bf16")}
EXPERIMENTS = {"smoke": "smoke", "ablation": "cpu", "recipe": "cpu", "shapes": "cpu", "paper": "gpu"}


def test_every_trainer_preset_names_its_device_and_precision():
    assert {p.stem for p in (config.CONF_DIR / "trainer").glob("*.yaml")} == set(TRAINERS)
    for name, want in TRAINERS.items():
        t = config.load([f"trainer={name}"]).trainer
        assert (t.device, t.precision) == want, name


def test_every_experiment_trains_on_its_trainers_device_and_precision():
    assert {p.stem for p in (config.CONF_DIR / "experiment").glob("*.yaml")} == set(EXPERIMENTS)
    for name, trainer in EXPERIMENTS.items():
        t = config.load([f"experiment={name}"]).trainer
        assert (t.device, t.precision) == TRAINERS[trainer], name



@pytest.mark.slow
def test_every_shape_is_one_change_that_builds_a_model_and_the_default_is_the_configured_one():
    from ablate.models import build_model

    base = config.load(["experiment=shapes"])
    assert base.trainer.budget_s > 0 and base.trainer.steps > 1000  # the budget ends a run, not the steps
    shapes = {p.stem for p in (config.CONF_DIR / "shape").glob("*.yaml")}
    assert {"default", "batch_8", "batch_32", "narrow", "wide", "context_1", "stride_4"} <= shapes
    assert config.load(["experiment=shapes", "shape=default"]) == base
    for name in sorted(shapes - {"default"}):
        app = config.load(["experiment=shapes", f"shape={name}"])
        changed = {k for k in ("model", "trainer") if getattr(app, k) != getattr(base, k)}
        assert len(changed) == 1, (name, changed)  # the model's shape or the batch's, not both
        model = build_model(app.model, app.raster, app.world)
        b = fake_batch()
        assert model(b["inputs"], b["ego_past"][:, -1, 3]).waypoints.shape == (2, app.world.future_steps, 2), name


def test_the_config_layer_and_the_data_cli_import_no_torch():
    """`ablate-data` and anything else that only reads the configuration stay light: no torch, no MLflow."""
    import subprocess
    import sys

    code = ("import sys, ablate.config, ablate.data.cli; ablate.config.load(['variant=F']); "
            "print(sorted(m for m in ('torch', 'mlflow') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]", out.stdout


# what `load([])` (conf/config.yaml's defaults) may set apart from the dataclasses' own defaults, and why: nothing
# today. A key listed here is a deliberate difference; any other is drift between conf/ and the code.
DIFFERS: dict[str, str] = {}


def test_one_source_of_defaults_the_composed_config_is_the_dataclasses():
    import dataclasses

    from ablate.identity import flatten

    composed = flatten(dataclasses.asdict(config.load([])))
    declared = flatten(dataclasses.asdict(config.AppConfig()))
    drift = {k: (composed.get(k), declared.get(k)) for k in set(composed) | set(declared)
             if composed.get(k) != declared.get(k) and k not in DIFFERS}
    assert drift == {}, f"conf/ and the dataclasses disagree (composed, dataclass): {drift}"


def test_a_groups_default_file_states_only_what_differs_from_its_dataclass():
    import dataclasses

    import yaml

    picks = [d for d in yaml.safe_load((config.CONF_DIR / "config.yaml").read_text())["defaults"] if isinstance(d, dict)]
    app = config.AppConfig()
    checked = 0
    for pick in picks:
        (group, name), = pick.items()
        path = config.CONF_DIR / group / f"{name}.yaml"
        if name is None or not path.exists() or group in ("variant", "recipe", "shape", "experiment"):
            continue
        node = app
        for part in group.split("/"):
            node = getattr(node, part, None)
        if not dataclasses.is_dataclass(node):
            continue  # model/<component>: one key of ModelConfig, checked by the parity test
        values = yaml.safe_load(path.read_text()) or {}
        same = [k for k, v in values.items() if dataclasses.asdict(node).get(k) == v]
        assert same == [], f"{path.relative_to(config.CONF_DIR)} restates its dataclass's defaults: {same}"
        checked += 1
    assert checked >= 8
