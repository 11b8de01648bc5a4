"""The typed configuration: Hydra composes conf/, the dataclass schemas check it before any work."""

from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, cast

import yaml
from hydra import compose, initialize_config_dir
from hydra.core.config_store import ConfigStore
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigAttributeError, ConfigKeyError, OmegaConfBaseException

from ablate.data.config import DataConfig
from ablate.drive.config import ClosedLoopConfig
from ablate.interpret.config import InterpretConfig
from ablate.models.config import ModelConfig
from ablate.raster.config import RasterConfig
from ablate.recipe import LossWeights, OptimConfig, TrainerConfig
from ablate.tracking import TrackingConfig
from ablate.world import WorldConfig

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
VARIANTS = tuple(sorted(p.stem for p in (CONF_DIR / "variant").glob("*.yaml")))  # A..F: conf/variant/ defines them


@dataclass
class AppConfig:
    RANGES: ClassVar[dict[str, str]] = {"seed": ">= 0"}
    world: WorldConfig = field(default_factory=WorldConfig)
    raster: RasterConfig = field(default_factory=RasterConfig)
    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    loss: LossWeights = field(default_factory=LossWeights)
    optim: OptimConfig = field(default_factory=OptimConfig)
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    interpret: InterpretConfig = field(default_factory=InterpretConfig)
    closed_loop: ClosedLoopConfig = field(default_factory=ClosedLoopConfig)
    seed: int = 0
    force: bool = False
    # a run killed under other code (another ablate.code_digest): same_code refuses to resume it, any_code resumes it
    # and records both commits
    resume: str = "same_code"
    # a FINISHED run of this config computed by other code: any_code reuses it (its own commit and digest stay on
    # it, the report shows them), same_code trains anew
    reuse: str = "any_code"

    def __post_init__(self) -> None:
        from ablate import ranges

        ranges.check(self)  # every number within the range its field declares
        for key in ("resume", "reuse"):
            if getattr(self, key) not in ("same_code", "any_code"):
                raise ValueError(f"{key} must be same_code or any_code, got {getattr(self, key)!r}")
        self.raster.check_horizon(self.world.speed_limit_mps[1], self.world.horizon_s)
        if self.closed_loop.enabled and self.closed_loop.scenes > self.data.test.n:
            raise ValueError(f"closed_loop.scenes={self.closed_loop.scenes} exceeds the test split's {self.data.test.n} "
                             "scenes; lower closed_loop.scenes or raise data.test.n")
        if self.closed_loop.val_scenes > self.data.val.n:
            raise ValueError(f"closed_loop.val_scenes={self.closed_loop.val_scenes} exceeds the validation split's "
                             f"{self.data.val.n} scenes; lower closed_loop.val_scenes or raise data.val.n")
        panel = self.interpret.seeds
        for name in ("train", "val", "test"):
            seeds = getattr(self.data, name).seeds
            if panel.start < seeds.stop and seeds.start < panel.stop:
                raise ValueError(f"interpret.panel_seed {panel.start} (seeds {panel.start}..{panel.stop - 1}) overlaps "
                                 f"data.{name} seeds {seeds.start}..{seeds.stop - 1}; move interpret.panel_seed")


ConfigStore.instance().store(name="ablate_schema", node=AppConfig)


class ConfigError(ValueError):
    """A configuration problem, phrased in one line."""


def _keys_at(path: str) -> list[str]:
    """Field names of the schema node at a dotted path ('' = the root)."""
    node: type = AppConfig
    for part in filter(None, path.split(".")):
        hints = {f.name: f for f in dataclasses.fields(node)} if dataclasses.is_dataclass(node) else {}
        if part not in hints:
            return []
        factory = hints[part].default_factory
        default = factory() if factory is not dataclasses.MISSING else None
        node = type(default)
    return [f.name for f in dataclasses.fields(node)] if dataclasses.is_dataclass(node) else []


def one_line(err: BaseException) -> str:
    """Hydra and OmegaConf errors span several lines; keep what names the key and the valid choices."""
    cause = err.__cause__ or err
    lines = [l.strip() for l in str(cause).splitlines() if l.strip()]
    if not lines:
        return cause.__class__.__name__
    if any(l.startswith("Available options") for l in lines):
        k = next(i for i, l in enumerate(lines) if l.startswith("Available options"))
        opts = [l for l in lines[k + 1 :] if not l.startswith(("Config search path", "provider="))]
        return f"{lines[0]}; available options: {', '.join(opts)}"
    key = next((l.split(":", 1)[1].strip() for l in lines if l.startswith("full_key:")), None)
    msg = f"{key}: {lines[0]}" if key else lines[0]
    if isinstance(cause, (ConfigKeyError, ConfigAttributeError)) and key:
        parent, _, leaf = key.rpartition(".")
        valid = _keys_at(parent)
        close = difflib.get_close_matches(leaf, valid, n=1)
        group = [] if parent else difflib.get_close_matches(key, groups(), n=1)  # varient=F: the group variant
        hint = (f"did you mean the config group '{group[0]}' ({group[0]}=<option>)? " if group and not close
                else f"did you mean '{close[0]}'? " if close else "")
        msg += f"; {hint}valid keys: {', '.join(valid)}" if valid else ""
    return msg


def groups() -> list[str]:
    """The config groups of conf/ (variant, model/attention, experiment, hydra/launcher, ...)."""
    return sorted({str(p.parent.relative_to(CONF_DIR)) for p in CONF_DIR.rglob("*.yaml") if p.parent != CONF_DIR})


def _group_file_problem(message: str) -> str | None:
    """A group file whose content landed in the wrong place: empty, or missing the `# @package` header its
    siblings have (its keys then nest under the group's own name). None when the message is not about that."""
    import re

    m = re.search(r"In '([\w/]+)': ValidationError raised while composing config", message)
    if not m or "Cannot convert 'DictConfig'" not in message:
        return None
    path = CONF_DIR / f"{m.group(1)}.yaml"
    if not path.exists():
        return None
    text = path.read_text()
    if not text.strip():
        return f"{path} is empty; a group file needs its `# @package` header and keys (see its siblings)"
    headers = {ln.strip() for sib in path.parent.glob("*.yaml") if sib != path
               for ln in sib.read_text().splitlines() if ln.startswith("# @package")}
    if "@package" not in text and headers:
        return (f"{path} has no `{sorted(headers)[0]}` header (its siblings have one), so its keys land under "
                f"{m.group(1).rpartition('/')[0].replace('/', '.')}; add the header as its first line")
    return None


def _extra_keys(node: DictConfig, path: str = "") -> list[str]:
    """Keys added with '+' to a schema node: OmegaConf would drop them silently when building the object."""
    out = []
    kind = OmegaConf.get_type(node)
    fields = {f.name for f in dataclasses.fields(kind)} if dataclasses.is_dataclass(kind) else None
    for k in map(str, node.keys()):
        full = f"{path}.{k}" if path else k
        if fields is not None and k not in fields:
            out.append(full)
        elif isinstance(node._get_node(k), DictConfig):
            out += _extra_keys(node[k], full)
    return out


def container(node: Any) -> dict[str, Any]:
    """A config mapping as a plain, resolved dict (OmegaConf's own return type is every kind of container)."""
    out = OmegaConf.to_container(node, resolve=True)
    if not isinstance(out, dict):
        raise ConfigError(f"expected a mapping of settings, got {type(out).__name__}: {out!r}"[:300])
    return cast(dict[str, Any], out)


def to_object(cfg: DictConfig) -> AppConfig:
    """Validate a composed config completely (types, keys, value ranges, combinations)."""
    extra = _extra_keys(cfg)
    if extra:
        parent = extra[0].rpartition(".")[0]
        raise ConfigError(f"{extra[0]}: no such key; valid keys: {', '.join(_keys_at(parent))}")
    try:
        merged = OmegaConf.merge(OmegaConf.structured(AppConfig), cfg)
        return cast(AppConfig, OmegaConf.to_object(merged))  # runs every __post_init__
    except (OmegaConfBaseException, HydraException) as err:
        raise ConfigError(one_line(err)) from None
    except ValueError as err:
        raise ConfigError(str(err)) from None


def load(overrides: list[str] | tuple[str, ...] = (), hydra_overrides: list[str] | tuple[str, ...] = ()) -> AppConfig:
    """Compose conf/config.yaml with Hydra-style overrides (`raster=paper world.dt_s=0.1`) and validate.
    hydra_overrides (`hydra/launcher=local`, `hydra.launcher.n_jobs=2`) are composed too, so that an unknown
    launcher or a typo there fails here, but they do not reach the AppConfig."""
    return to_object(_compose(overrides, hydra_overrides))


def resolved(overrides: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """What a job of these ablate-train overrides resolves to, as its identity hashes it (ablate.identity.config_key):
    the config without Hydra's own settings, which the overrides for `hydra` only reach."""
    own = [o for o in overrides if not o.lstrip("+~").startswith("hydra")]
    return container(_compose(own, [o for o in overrides if o not in own]))


def _compose(overrides: list[str] | tuple[str, ...], hydra_overrides: list[str] | tuple[str, ...]) -> DictConfig:
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            cfg = compose(config_name="config", overrides=list(overrides) + list(hydra_overrides),
                          return_hydra_config=bool(hydra_overrides))
    except yaml.MarkedYAMLError as err:  # a broken file in conf/: where, and what the parser expected
        mark = err.problem_mark
        where = f"{mark.name}, line {mark.line + 1}, column {mark.column + 1}" if mark else "a file in conf/"
        raise ConfigError(f"{where}: {err.problem or err}" + (f" ({err.context})" if err.context else "") +
                          "; fix the YAML there") from None
    except (OmegaConfBaseException, HydraException) as err:
        raise ConfigError(_group_file_problem(str(err)) or one_line(err)) from None
    if hydra_overrides:
        cfg = OmegaConf.masked_copy(cfg, [str(k) for k in cfg.keys() if k != "hydra"])
    return cfg


def model_config(variant: str, *overrides: str) -> ModelConfig:
    """The model of a variant as conf/ composes it (conf/variant/<variant>.yaml), with Hydra-style overrides:
    `model_config("F", "model/feature_net=debug", "model.z_dim=8")`."""
    return load([f"variant={variant}", *overrides]).model


def run_label(overrides: list[str] | tuple[str, ...], varying: set[str] | None = None) -> tuple[str, str]:
    """(label, short) of a job from its overrides: the variant, then what the overrides change from that variant's
    preset (within the same experiment), group choices by their last name: ("B · attention=atrous", "B·atrous").
    The seed, where a job writes (tracking, data root, ...) and settings that change no result are not named: the
    seeds of one configuration share its label. varying: in a sweep, the keys it sweeps; what every job shares
    (`trainer=smoke`, `data.train.n=8`) is the sweep's setting, in its parent's overrides, not a row's name."""
    from ablate.identity import NOT_IDENTITY

    def key(o: str) -> str:
        return o.partition("=")[0].lstrip("+~")

    preset = [o for o in overrides if key(o) in ("variant", "experiment")]
    rest = [o for o in overrides if key(o) not in ("variant", "experiment", "seed") and not key(o).startswith("hydra")
            and not any(key(o) == n or key(o).startswith(n + ".") for n in NOT_IDENTITY)
            and (varying is None or key(o) in varying)]
    variant = next((o.partition("=")[2] for o in preset if key(o) == "variant"), "custom")
    if not rest:
        return variant, variant
    from hydra.core.global_hydra import GlobalHydra

    try:
        if GlobalHydra.instance().is_initialized():  # inside ablate-train: Hydra's own search path is conf/
            base = compose(config_name="config", overrides=preset, return_hydra_config=True)
        else:
            with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
                base = compose(config_name="config", overrides=preset, return_hydra_config=True)
    except (OmegaConfBaseException, HydraException):
        base = None
    choices = dict(base.hydra.runtime.choices) if base is not None else {}
    long, short = [], []
    for o in rest:
        k, v = key(o), o.partition("=")[2]
        if k in choices or "/" in k:
            if str(choices.get(k)) != v:
                long.append(f"{k.rsplit('/', 1)[-1]}={v}")
                short.append(v)
            continue
        was = OmegaConf.select(base, k, default=None) if base is not None else None
        try:
            same = was is not None and yaml.safe_load(v) == was
        except yaml.YAMLError:
            same = False
        if not same:
            long.append(f"{k}={v}")
            short.append(f"{k.rsplit('.', 1)[-1]}={v}")
    if not long:
        return variant, variant
    return f"{variant} · {' '.join(long)}", "·".join([variant, *short])
