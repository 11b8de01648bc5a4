"""The dependency direction: world and raster import neither torch, hydra nor mlflow; the model layers (nn, models,
metrics, losses) import neither hydra nor mlflow; only tracking imports mlflow."""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "ablate"
LEAVES = ["world", "raster"]


def imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):  # `import ablate.tracking` counts as ablate.tracking, not only ablate
            out |= {a.name.split(".")[0] for a in node.names} | {a.name for a in node.names if "." in a.name}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module.split(".")[0] if node.level == 0 else "")
            if node.module.startswith("ablate."):
                out.add(node.module)
    return out


@pytest.mark.parametrize("leaf", LEAVES)
def test_leaves_import_no_orchestration(leaf):
    paths = list((PKG / leaf).rglob("*.py"))
    assert paths, leaf
    for path in paths:
        found = imports(path)
        assert not found & {"hydra", "omegaconf", "mlflow", "torch"}, path
        assert not any(m.startswith(("ablate.data", "ablate.config")) for m in found), path


MODEL_LAYERS = ["nn", "models", "metrics.py", "losses.py"]


@pytest.mark.parametrize("layer", MODEL_LAYERS)
def test_model_layers_import_no_orchestration(layer):
    paths = [PKG / layer] if layer.endswith(".py") else list((PKG / layer).rglob("*.py"))
    assert paths and all(p.exists() for p in paths), layer
    for path in paths:
        found = imports(path)
        assert not found & {"hydra", "omegaconf", "mlflow"}, path
        assert not any(m.startswith(("ablate.config", "ablate.tracking", "ablate.sweep", "ablate.train")) for m in found), path


def test_the_import_walk_sees_dotted_imports(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("import ablate.tracking\nimport os.path\nfrom ablate.sweep import plan\n")
    assert {"ablate", "ablate.tracking", "os", "os.path", "ablate.sweep"} <= imports(f)


def test_world_does_not_import_raster():
    for path in (PKG / "world").rglob("*.py"):
        assert not any(m.startswith("ablate.raster") for m in imports(path)), path


def test_only_tracking_imports_mlflow():
    for path in PKG.rglob("*.py"):
        if path.name != "tracking.py":
            assert "mlflow" not in imports(path), path


def test_the_config_layer_imports_no_engine_and_no_launcher():
    """Composing a config (ablate.config, and the recipe it reads) needs neither the training engine nor a
    launcher: those are the train command's."""
    for path in (PKG / "config.py", PKG / "recipe.py"):
        found = imports(path)
        assert "torch" not in found, path
        assert not any(m.startswith(("ablate.engine", "ablate.losses", "ablate.sweep", "ablate.train")) for m in found), path


def test_only_tracking_talks_to_the_mlflow_client():
    """The store's client is reached through tracking's functions alone: a `.client.` call elsewhere is MLflow
    spreading again."""
    for path in PKG.rglob("*.py"):
        if path.name != "tracking.py":
            assert ".client." not in path.read_text(), path


def test_tracking_imports_nothing_above_it():
    """tracking sits low: it may import the file helpers and identity, never the sweep, the report or training."""
    found = {m for m in imports(PKG / "tracking.py") if m.startswith("ablate.")}
    assert found and found <= {"ablate.fs", "ablate.identity"}, found


def test_reporting_imports_nothing_that_runs_sweeps():
    """ablate.report reads what sweeps wrote; running them (callbacks, the job plan, launchers, ablate-decide) is
    ablate.sweep's, which may import the report, never the other way round."""
    paths = list((PKG / "report").rglob("*.py"))
    assert paths
    for path in paths:
        assert not any(m.startswith(("ablate.sweep", "ablate.train")) for m in imports(path)), path


def test_composing_a_config_loads_no_cache_builder_and_no_renderer():
    """DataConfig and RasterConfig live in data/config.py and raster/config.py: loading a config imports neither
    the cache builder nor the renderer (OpenCV), nor torch or MLflow."""
    import subprocess
    import sys

    code = ("import sys, ablate.config; print(sorted(m for m in ('ablate.data.cache', 'ablate.raster.render', 'cv2', "
            "'torch', 'mlflow') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=PKG.parent).stdout
    assert out.strip() == "[]", out
