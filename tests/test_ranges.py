"""Every numeric field of the schema declares its valid range, and a value outside it is refused before anything
runs, in one line that names the field."""

import dataclasses

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from ablate import ranges
from ablate.config import CONF_DIR, AppConfig, ConfigError, to_object


def numeric_fields(obj=None, prefix=""):
    obj = AppConfig() if obj is None else obj
    for f in dataclasses.fields(obj):
        x = getattr(obj, f.name)
        if dataclasses.is_dataclass(x):
            yield from numeric_fields(x, f"{prefix}{f.name}.")
        elif ranges.numeric(x):
            yield prefix + f.name, type(obj).RANGES[f.name], x


FIELDS = list(numeric_fields())


@pytest.fixture(scope="module")
def base():
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="config")


def test_every_numeric_field_declares_its_range():
    assert ranges.undeclared(AppConfig()) == []
    assert len(FIELDS) > 80
    for path, spec, default in FIELDS:
        assert ranges.holds(spec, float(default)), f"{path}'s default {default} lies outside its own range {spec}"


@pytest.mark.parametrize("path, spec, default", FIELDS, ids=[p for p, _, _ in FIELDS])
def test_a_value_outside_a_fields_range_is_refused_in_one_line(base, path, spec, default):
    bad = ranges.outside(spec)
    cfg = base.copy()
    OmegaConf.update(cfg, path, int(bad) if isinstance(default, int) and bad == int(bad) else bad, merge=False)
    with pytest.raises(ConfigError) as err:
        to_object(cfg)
    assert "\n" not in str(err.value) and path.rpartition(".")[2] in str(err.value), str(err.value)


@pytest.mark.parametrize("path, value", [("world.expert.accel_max_mps2", 0), ("world.warmup_s", -1),
                                         ("loss.perception", 1e300), ("optim.lr", float("nan"))])
def test_the_values_that_used_to_crash_later_are_refused_first(base, path, value):
    cfg = base.copy()
    OmegaConf.update(cfg, path, value, merge=False)
    with pytest.raises(ConfigError, match=rf"{path.replace('.', '[.]')} must"):
        to_object(cfg)


def test_a_range_spec_reads_both_ways():
    assert ranges.holds("> 0", 0.1) and not ranges.holds("> 0", 0) and not ranges.holds(">= 0", float("inf"))
    assert ranges.holds("[0, 1]", 1) and not ranges.holds("(0, 1]", 0) and not ranges.holds("[0, 1)", 1)
    with pytest.raises(ValueError, match="not a range"):
        ranges.holds("positive", 1)
