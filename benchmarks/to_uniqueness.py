"""Is the TO's optimum unique? Per family (drive, trot), solve one member and the same member
with its goal moved by 1 mm in x and y and 1 mrad in yaw, and report how far apart the two
solutions' blocks are (base, wheel positions, wheel node velocities, contact forces in m g / 4),
and how far the member's solution moves when IPOPT re-solves it from itself (the primal alone: IPOPT
re-centres it, and wanders along any direction the costs leave free); with the default costs and
without the two that fix the wheels' rolling positions and the internal forces (`wheel_offset`,
`force_norm`). A map from goal to solution that jumps this much cannot be learned.

Writes ``results/to_uniqueness.json``. Run from ``benchmarks/``: ``PYTHONPATH=.. python to_uniqueness.py``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from baselines.warmstart.families import family
from planners.to.formulation import TOConfig
from planners.to.solver import plan


def _group(name: str) -> str | None:
    """The group of a layout block: base_*, <leg>_pos, <leg>_vel, <leg>_force (others: None)."""
    if name.startswith("base_"):
        return "base"
    suffix = name.rsplit("_", 1)[-1]
    return {"pos": "wheel_pos", "vel": "wheel_vel", "force": "force"}.get(suffix)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--index", type=int, default=0, help="family member (default 0)")
    parser.add_argument("--families", default="drive,trot", help="comma list (default drive,trot)")
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "results")
    args = parser.parse_args(argv)
    without = TOConfig()
    without.costs.update(wheel_offset=0.0, force_norm=0.0)
    out = {"index": args.index, "delta": 1e-3, "date": time.strftime("%Y-%m-%d")}
    for name in args.families.split(","):
        fam = family(name)
        params = fam.sample(args.index)
        out[name] = {}
        for label, config in (("default_costs", TOConfig()), ("without_wheel_offset_force_norm", without)):
            a = plan(fam.scenario(params), config=config)
            b = plan(fam.scenario(params + 1e-3), config=config)
            again = plan(fam.scenario(params), config=config, initial_guess=a.w)
            row = {"iterations": [a.stats["iterations"], b.stats["iterations"], again.stats["iterations"]]}
            for key, other in (("max_change", b), ("resolve_max_change", again)):
                diff = np.abs(other.w - a.w)
                for block in a.layout:
                    group = _group(block["name"])
                    if group and block["size"]:
                        part = diff[block["start"] : block["start"] + block["size"]]
                        row[f"{key}_{group}"] = max(row.get(f"{key}_{group}", 0.0), float(part.max()))
            print(name, label, row, flush=True)
            out[name][label] = row
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "to_uniqueness.json").write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
