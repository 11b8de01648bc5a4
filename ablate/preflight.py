"""`ablate-train`'s checks before Hydra starts: the command line read as Hydra reads it, every value of a swept key
composed and validated (the component names and the raster's channels too, in the model layer), the tracking
store opened. A problem is one line and exit status 2, before any data is built."""

from __future__ import annotations

import os
import sys

from ablate.config import CONF_DIR, ConfigError, load, one_line


def _overrides(argv: list[str]) -> list[str]:
    """The overrides among Hydra's arguments (not flags)."""
    return [a for a in argv if not a.startswith("-") and "=" in a]


def expand(argv: list[str]) -> tuple[list[str], list[str], list[list[str]]]:
    """Hydra's own reading of the command line's overrides: (fixed config overrides, hydra ones, and per swept
    key its values as overrides). Lists, quoted strings, `range`, `choice` and `glob` mean what they mean in Hydra."""
    from hydra._internal.config_loader_impl import ConfigLoaderImpl
    from hydra._internal.utils import create_config_search_path
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    loader = ConfigLoaderImpl(config_search_path=create_config_search_path(str(CONF_DIR)))
    try:
        parsed = OverridesParser.create(config_loader=loader).parse_overrides(_overrides(argv))
        base: list[str] = []
        hydra_: list[str] = []
        swept: list[list[str]] = []
        for o in parsed:
            key = o.get_key_element()
            if o.is_sweep_override():
                swept.append([f"{key}={v}" for v in o.sweep_string_iterator()])
            else:
                (hydra_ if key.lstrip("+~").startswith("hydra") else base).append(f"{key}={o.get_value_element_as_str()}")
    except HydraException as err:
        raise ConfigError(f"{one_line(err)}; see Hydra's override grammar (key=value, key=a,b, range(0,3), glob(*))") from None
    return base, hydra_, swept


def preflight(argv: list[str]) -> None:
    """Before Hydra starts: the configuration (every value of a swept key) validates, and the tracking
    store opens (a dead server or an unwritable folder fails here, in one line, not in every job)."""
    from ablate.tracking import TrackingError, open_store

    try:
        base, hydra_, swept = expand(argv)
        app = _components(load(base, hydra_))
        apps = [app]
        for values in swept:
            for v in values:
                apps.append(_components(load(base + [v])))
        if int(os.environ.get("RANK", "0")) == 0:  # under torchrun only rank 0 uses the store and builds the data
            open_store(app.tracking)
            _space(apps)
    except (ConfigError, TrackingError) as err:
        print(f"ablate-train: error: {err}", file=sys.stderr)
        sys.exit(2)


def _space(apps) -> None:
    """The dataset caches the run or sweep still has to build fit on their disk (a full disk would fail them half
    built, or in every job at once)."""
    from pathlib import Path

    from ablate.data.cache import cache_bytes, cache_key, check, check_space, split_world
    from ablate.data.config import SPLITS

    need: dict[Path, list[int]] = {}
    seen: set[Path] = set()
    for app in apps:
        root = (Path(app.data.root) / "data").absolute()
        if app.data.source == "womd":  # its size is known once converted: the shards must be there
            from ablate.womd.reader import shards
            from ablate.womd.tfrecord import WomdError

            try:
                for s in SPLITS:
                    shards(app.data.womd.shards_of(s))
            except WomdError as err:
                raise ConfigError(str(err)) from None
            continue
        for s in SPLITS:
            world, split = split_world(app.world, app.data, s), getattr(app.data, s)
            key = cache_key(world, app.raster, split)
            folder = root / f"{s}-{key}"
            if folder in seen or (folder.exists() and check(folder, key) is None):
                continue
            seen.add(folder)
            need.setdefault(root, []).append(cache_bytes(world, app.raster, split.n))
    for root, sizes in need.items():
        where = root
        while not where.exists() and where != where.parent:  # the folder may not exist yet: its disk does
            where = where.parent
        try:
            check_space(where, sum(sizes), f"{len(sizes)} split(s) to build")
        except OSError as err:
            raise ConfigError(str(err)) from None


def _components(app):
    """What `load` leaves to the model layer (it imports torch): every component's name is registered and the
    raster gives the channels the model reads."""
    from ablate.models.build import check_compatible

    try:
        check_compatible(app.model, app.raster, app.world.past_frames)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    return app
