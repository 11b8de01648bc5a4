"""`ablate-data build|show|verify [overrides...]`: dataset caches from the command line."""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time

from ablate.data.cache import check
from ablate.data.config import SPLITS
from ablate.data.sources import build_split, split_folder

USAGE = """examples:
  ablate-data build                          # the smoke splits (conf/data/smoke.yaml)
  ablate-data build data=default raster=paper
  ablate-data show --split val --n 6 --out runs/preview/val.png
  ablate-data verify                         # checksum every file of every split
  ablate-data build data=womd data.womd.path=<a WOMD shard, a folder of them or a glob>"""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ablate-data", description=__doc__, epilog=USAGE,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("command", choices=["build", "show", "verify"])
    p.add_argument("overrides", nargs="*", help="Hydra-style overrides: group=option or key=value")
    p.add_argument("--split", default=None, help=f"one of {', '.join(SPLITS)} (build/verify: all by default; show: train)")
    p.add_argument("--n", type=int, default=4, help="samples in the preview (show)")
    p.add_argument("--out", default="runs/preview/data.png", help="preview PNG path (show)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    args = _parser().parse_args(argv)
    from ablate.config import ConfigError, load
    from ablate.womd.tfrecord import WomdError

    try:
        cfg = load(args.overrides)
        if args.split is not None and args.split not in SPLITS:
            raise ConfigError(f"unknown split {args.split!r}; valid: {', '.join(SPLITS)}")
        splits = [args.split] if args.split else (list(SPLITS) if args.command != "show" else ["train"])
        for name in splits:
            if args.command == "verify":
                folder = split_folder(cfg.world, cfg.raster, cfg.data, name)
                why = check(folder, folder.name.split("-", 1)[1], full=True) if folder.exists() else "not built"
                print(f"{name}: {folder} {'ok' if why is None else why}")
                if why is not None:
                    return 1
                continue
            t0 = time.perf_counter()
            folder = build_split(cfg.world, cfg.raster, cfg.data, name, progress=not args.quiet)
            manifest = json.loads((folder / "manifest.json").read_text())
            print(f"{name}: {manifest['n']} samples in {folder} ({time.perf_counter() - t0:.2f} s)")
            if args.command == "show":
                from ablate.data.dataset import DrivingDataset
                from ablate.data.preview import write_preview

                out = write_preview(DrivingDataset(folder), args.out, args.n)
                print(f"preview: {out}")
    except (ConfigError, OSError, WomdError) as err:
        print(f"ablate-data: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ablate-data: interrupted; no partial cache was kept", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
