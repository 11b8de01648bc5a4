"""Does the expert break a rule? Drive it closed loop over a seed range of the world (the test split's seeds by
default) and list every scene where the rules (ablate/drive/rules.py) find something, with the rules it broke.

    python benchmarks/expert.py [--first 2000000] [--scenes 400]
"""

from __future__ import annotations

import argparse
import time


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--first", type=int, default=2_000_000)
    p.add_argument("--scenes", type=int, default=400)
    a = p.parse_args()

    from ablate.drive.rollout import Expert, run
    from ablate.drive.rules import RULES, judge
    from ablate.world import WorldConfig
    from ablate.world.scenarios import build_spec

    world = WorldConfig()
    t0 = time.perf_counter()
    drives = run([build_spec(a.first + i, world, None) for i in range(a.scenes)], world, Expert(), 8.0, batch=50)
    judged = [(d, judge(d, d)) for d in drives]
    broken = {d.spec.seed: (d.spec.kind, [r for r in RULES if m[r]]) for d, m in judged if any(m[r] for r in RULES)}
    print(f"the expert on seeds {a.first}..{a.first + a.scenes - 1}, 8 s each ({time.perf_counter() - t0:.0f} s): "
          f"{len(broken)} scene(s) with a rule broken")
    for seed, (kind, rules) in sorted(broken.items()):
        print(f"  {seed} ({kind}): {', '.join(rules)}")


if __name__ == "__main__":
    main()
