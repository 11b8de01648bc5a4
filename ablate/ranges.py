"""The valid range of every numeric field of the configuration, declared beside the field and checked before
anything runs.

Each config dataclass declares `RANGES: ClassVar[dict[str, str]]`, one spec per numeric field: `> 0`, `>= 1`,
`[0, 1]`, `(0, 10]`, ... Every number must also be finite. `check` walks a whole configuration (the root's
`__post_init__` calls it) and raises ValueError in the one-line form of the other checks,
`world.expert.accel_max_mps2 must be > 0, got 0`. A number that passes the schema's types but not its range would
otherwise crash a job later (a division by zero in the expert, an overflowing loss weight)."""

from __future__ import annotations

import math
import re
from dataclasses import fields, is_dataclass
from typing import Any

_BOUND = re.compile(r"^(>=|>|<=|<)\s*(\S+)$")
_INTERVAL = re.compile(r"^([\[(])\s*(\S+)\s*,\s*(\S+)\s*([\])])$")


def holds(spec: str, x: float) -> bool:
    """Whether x lies in the range `spec` (finite numbers only)."""
    if not math.isfinite(x):
        return False
    if m := _BOUND.match(spec):
        op, b = m.group(1), float(m.group(2))
        return {">=": x >= b, ">": x > b, "<=": x <= b, "<": x < b}[op]
    if m := _INTERVAL.match(spec):
        lo, hi = float(m.group(2)), float(m.group(3))
        return (x >= lo if m.group(1) == "[" else x > lo) and (x <= hi if m.group(4) == "]" else x < hi)
    raise ValueError(f"not a range: {spec!r} (use '> 0', '>= 1', '[0, 1]', '(0, 10]', ...)")


def phrase(spec: str) -> str:
    return f"lie in {spec}" if _INTERVAL.match(spec) else f"be {spec}"


def numeric(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def check(obj: Any, prefix: str = "") -> None:
    """Every numeric field of `obj` and of the dataclasses inside it finite and within its declared range."""
    declared: dict[str, str] = getattr(type(obj), "RANGES", {})
    for f in fields(obj):
        x = getattr(obj, f.name)
        if is_dataclass(x) and not isinstance(x, type):
            check(x, f"{prefix}{f.name}.")
        elif numeric(x):
            spec = declared.get(f.name)
            if spec is not None and not holds(spec, float(x)):
                raise ValueError(f"{prefix}{f.name} must {phrase(spec)}, got {x}")
            if spec is None and not math.isfinite(float(x)):
                raise ValueError(f"{prefix}{f.name} must be a finite number, got {x}")


def undeclared(obj: Any, prefix: str = "") -> list[str]:
    """The numeric fields with no declared range (a test holds this list empty)."""
    out = []
    declared: dict[str, str] = getattr(type(obj), "RANGES", {})
    for f in fields(obj):
        x = getattr(obj, f.name)
        if is_dataclass(x) and not isinstance(x, type):
            out += undeclared(x, f"{prefix}{f.name}.")
        elif numeric(x) and f.name not in declared:
            out.append(prefix + f.name)
    return out


def outside(spec: str) -> float:
    """A value just outside the range `spec` (for the tests that try one per field)."""
    if m := _BOUND.match(spec):
        op, b = m.group(1), float(m.group(2))
        return {">=": b - 1, ">": b, "<=": b + 1, "<": b}[op]
    m = _INTERVAL.match(spec)
    if m is None:
        raise ValueError(f"not a range: {spec!r}")
    return float(m.group(2)) - 1 if m.group(1) == "[" else float(m.group(2))
