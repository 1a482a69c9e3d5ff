"""The feedback MPC's cost and the expert's closed loop, on one core.

For TrotForward and Gap, the expert (TO -> IK -> MPC -> WBC in MuJoCo) runs with several MPC
settings: knot counts N = 10 / 20 / 25 over the 1 s horizon at 20 Hz, N = 20 at 100 Hz, the
optional torque limits, the wheel-aware model (contact points as states, `MpcConfig.model`), and
both models with the whole Riccati recursion at every update (`MpcConfig.gain_refresh` = 1; the
default recomputes it whole every 4th update). Each row: MPC update time (median, p99; the whole
update: reference, model linearization, QP update, OSQP, gains), OSQP iterations, QP size,
tracking error (the shared metric), and the whole pipeline's real-time factor. Also draws the MPC's
predicted base motion against the reference and the measured motion on the Gap (thesis Fig. 3.3).

Targets: MPC median <= 10 ms (aim 5 ms) on one core, the pipeline faster than real time (issue 5);
the wheel-aware model's median <= 5 ms and p99 <= 10 ms, the expert's closed loop >= 3x real
time (issue 18).
Writes ``results/mpc_benchmark.{json,md}`` and ``results/mpc/gap_predictions.png``.
Run: ``python benchmarks/mpc_benchmark.py``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
from common import pin_to_one_core  # benchmarks/common.py (scripts run from this folder)

from controllers.expert import ExpertPolicy
from controllers.mpc import MpcConfig
from wl_envs.env import WheeledLeggedEnv

SETTINGS = {
    "N=20, 20 Hz (default)": {},
    "N=10, 20 Hz": {"knot_dt": 0.1},
    "N=25, 20 Hz": {"knot_dt": 0.04},
    "N=20, 100 Hz": {"update_rate_hz": 100.0},
    "N=20, 20 Hz, torque limits": {"torque_limits": True},
    "N=20, 20 Hz, wheel-aware": {"model": "wheels"},
    "N=20, 20 Hz, whole Riccati each update": {"gain_refresh": 1},
    "N=20, 20 Hz, wheel-aware, whole Riccati each update": {"model": "wheels", "gain_refresh": 1},
}


def _episode(name: str, settings: dict) -> tuple[dict, ExpertPolicy, WheeledLeggedEnv]:
    env = WheeledLeggedEnv(name)
    policy = ExpertPolicy(env, mpc_config=MpcConfig(**settings))
    obs, _ = env.reset(seed=0)
    terminated = False
    t0 = time.perf_counter()
    steps = 0
    for _ in range(env.max_episode_steps):
        action, _ = policy.predict(obs)
        obs, _, terminated, _, _ = env.step(action)
        steps += 1
        if terminated:
            break
    wall = time.perf_counter() - t0
    info = policy.info()
    errors = env.tracking_errors()
    mpc = policy.mpc
    row = {
        "scenario": name,
        "n_knots": mpc.N,
        "qp_variables": mpc.nz,
        "qp_rows": mpc.n_rows,
        "fell": bool(terminated),
        "tracking_error_m": errors.position_m,
        "max_error_m": errors.max_position_m,
        "realtime_factor": steps * env.control_dt / wall,
        **{k: info[k] for k in info if k.startswith("mpc_") or k.startswith("wbc_solve")},
    }
    return row, policy, env


def _plot_predictions(policy: ExpertPolicy, env: WheeledLeggedEnv, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ref, log = env.reference, env.rollout_log()
    fig, axes = plt.subplots(1, 2, figsize=(13, 4), constrained_layout=True)
    for ax, dim, label in ((axes[0], 0, "base x [m]"), (axes[1], 2, "base z [m]")):
        ax.plot(ref.t, ref.base_pos[:, dim], "k--", lw=2, label="TO reference")
        ax.plot(log.t, log.base_pos[:, dim], "tab:red", lw=2, label="measured")
        for i, (t0, x) in enumerate(policy.predictions[::2]):
            times = t0 + policy.mpc.config.knot_dt * np.arange(len(x))
            ax.plot(times, x[:, dim], color="tab:blue", lw=0.8, alpha=0.7, label="MPC predictions" if i == 0 else None)
        ax.set_xlim(0, ref.duration)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(label)
        ax.legend()
    fig.suptitle(f"{env.scenario.name}: MPC predictions every 0.1 s (1 s horizon) against the reference")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _linearization_cost(n_knots: int = 20, calls: int = 100) -> dict:
    """The MPC's mapped RK4 linearization per update [ms]: casadi's VM vs the compiled C."""
    from controllers.mpc import _srb_step_linearization
    from wl_envs.codegen import compiled
    from wl_envs.robot.control_model import ControlModel
    from wl_envs.robot.params import default_robot_params

    model = ControlModel(default_robot_params(), 0.8)  # the MPC's body
    step = _srb_step_linearization(model.mass, model.inertia_B, model.com_B, model.gravity_W, 0.05)
    mapped = step.map(n_knots)
    args = [np.random.default_rng(0).random((12, n_knots)) for _ in range(3)]
    out = {}
    for label, fn in (("casadi_vm_ms", mapped), ("compiled_ms", compiled(mapped))):
        fn(*args)
        t0 = time.perf_counter()
        for _ in range(calls):
            fn(*args)
        out[label] = (time.perf_counter() - t0) / calls * 1e3
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results"))
    args = parser.parse_args(argv)
    pinned = pin_to_one_core()
    rows = []
    for label, settings in SETTINGS.items():
        for name in ("TrotForward", "Gap"):
            row, policy, env = _episode(name, settings)
            row["setting"] = label
            rows.append(row)
            if name == "Gap" and not settings:
                _plot_predictions(policy, env, args.out / "mpc" / "gap_predictions.png")
    lines = [
        "## Expert (TO -> IK -> MPC -> WBC) closed loop, one core (target: MPC median <= 10 ms, aim 5 ms)",
        "",
        "| setting | scenario | QP vars / rows | MPC median / p99 [ms] | OSQP iterations | failures "
        "| mean error [m] | max [m] | fell | real-time factor |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['setting']} | {r['scenario']} | {r['qp_variables']} / {r['qp_rows']} | "
            f"{r['mpc_solve_ms_median']:.2f} / {r['mpc_solve_ms_p99']:.2f} | {r['mpc_iterations_median']:.0f} | "
            f"{r['mpc_failures']} | {r['tracking_error_m']:.4f} | {r['max_error_m']:.4f} | "
            f"{'yes' if r['fell'] else 'no'} | {r['realtime_factor']:.2f} |"
        )
    table = "\n".join(lines) + "\n"
    print(table)
    linearization = _linearization_cost()
    table += (
        f"\nLinearization of the 20 RK4 steps per update: {linearization['casadi_vm_ms']:.2f} ms in casadi's VM, "
        f"{linearization['compiled_ms']:.2f} ms compiled.\n"
    )
    print(table.splitlines()[-1])
    results = {
        "linearization": linearization,
        "rows": rows,
        "cpu": platform.processor() or platform.machine(),
        "affinity": pinned,
        "date": time.strftime("%Y-%m-%d"),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "mpc_benchmark.json").write_text(json.dumps(results, indent=2) + "\n")
    (args.out / "mpc_benchmark.md").write_text(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
