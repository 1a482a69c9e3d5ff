"""Figures of the foundation: MuJoCo vs pinocchio agreement and terrain height vs ray casts.

Prints and writes ``results/foundation.json``: the largest difference over random states of the
mass matrix, bias forces, wheel centres and wheel contact-point Jacobians (after the documented
state conversion), and per terrain the largest |ray-cast height - height(x, y)| away from edges.
Run: ``python benchmarks/foundation_checks.py [--samples 100] [--rays 1000]``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import mujoco
import numpy as np

from wl_envs.robot.agreement import model_agreement
from wl_envs.robot.params import default_robot_params
from wl_envs.scene import build_scene
from wl_envs.terrain import TERRAIN_GROUP, TERRAINS, make_terrain


def terrain_errors(rays: int, rng: np.random.Generator) -> dict[str, float]:
    params, out = default_robot_params(), {}
    groups = np.zeros(6, np.uint8)
    groups[TERRAIN_GROUP] = 1
    for kind in TERRAINS:
        terrain = make_terrain(kind)
        m = build_scene(params, terrain)
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        xs, ys = rng.uniform(-1.5, 5.5, rays), rng.uniform(-1.8, 1.8, rays)
        keep = terrain.edge_distance(xs, ys) > 0.01
        geom = np.zeros(1, np.int32)
        z = np.array(
            [
                5.0 - mujoco.mj_ray(m, d, np.array([x, y, 5.0]), np.array([0, 0, -1.0]), groups, 1, -1, geom)
                for x, y in zip(xs[keep], ys[keep], strict=True)
            ]
        )
        out[kind] = {
            "rays": int(keep.sum()),
            "max_error_m": float(np.abs(z - terrain.height(xs[keep], ys[keep])).max()),
        }
    return out


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=100, help="random robot states (default 100)")
    parser.add_argument("--rays", type=int, default=1000, help="rays per terrain (default 1000)")
    parser.add_argument("--out", type=Path, default=Path("results"), help="output folder (default results/)")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    result = {
        "model_agreement_max_abs": model_agreement(default_robot_params(), args.samples, rng),
        "terrain": terrain_errors(args.rays, rng),
        "samples": args.samples,
    }
    print(json.dumps(result, indent=2))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "foundation.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main()
