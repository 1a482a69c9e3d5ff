"""`wl-plan`: solve the trajectory optimization of scenarios and save their Trajectory files."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from planners.to.feasibility import feasibility_report, passes
from planners.to.formulation import TOConfig, relaxed_config
from planners.to.solver import plan
from wl_envs.errors import PlanningError, WlEnvsError
from wl_envs.files import check_writable
from wl_envs.robot.params import default_robot_params
from wl_envs.scenarios import SCENARIOS, make_scenario
from wl_envs.trajectory import Trajectory

CHECK_DT_RANGE = (0.001, 0.04)  # [s]: finer than the TO's knots, at most the coarse check's grid


def _positive(value: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        x = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {value!r}") from None
    if not (math.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {value!r}")
    return x


def _check_dt(value: str) -> float:
    lo, hi = CHECK_DT_RANGE
    try:
        x = float(value)
    except ValueError:
        x = math.nan
    if not lo <= x <= hi:  # NaN fails too
        raise argparse.ArgumentTypeError(f"must be a step in [{lo}, {hi}] s (default 0.01), got {value!r}")
    return x


def _solve_one(
    name: str,
    out: Path,
    config: TOConfig,
    check_dt: float,
    plot: bool,
    verbose: bool,
    initial_guess: Path | None = None,
) -> bool:
    scenario = make_scenario(name)
    guess = Trajectory.load(initial_guess) if initial_guess is not None else None
    try:
        result = plan(scenario, config=config, verbose=verbose, initial_guess=guess)
    except PlanningError as e:
        print(f"{name}: FAILED ({e.status}): {e}")
        return False
    fine = feasibility_report(result, check_dt)
    coarse = feasibility_report(result, 0.04)
    result.trajectory.meta["feasibility"] = {f"dt_{check_dt}": fine, "dt_0.04": coarse}
    # where IPOPT started: the gait's heuristic, or the trajectory given (its file name)
    result.trajectory.meta["initial_guess"] = "heuristic" if initial_guess is None else Path(initial_guess).name
    path = result.trajectory.save(out)
    st = result.stats
    ok = passes(fine)
    print(
        f"{name}: {st['status']}{' (accepted at the cap: checked)' if st.get('accepted_at_cap') else ''}, "
        f"{st['iterations']} iterations, solve {st['solve_time_s']:.2f} s "
        f"(build {st['build_time_s']:.1f} s), {st['n_variables']} variables, {st['n_constraints']} constraints"
    )
    print(
        f"  fine-grid ({check_dt} s) check {'passes' if ok else 'FAILS'}: "
        + ", ".join(f"{k} {v:.2g}" for k, v in fine.items())
    )
    print(
        "  coarse-grid (0.04 s) check: "
        + ", ".join(f"{k} {v:.2g}" for k, v in coarse.items() if k.startswith("dynamics"))
    )
    print(f"  saved {path} and {path.with_suffix('.json')}")
    if plot:
        from planners.plots import plot_trajectory

        print(f"  figure {plot_trajectory(result.trajectory, path.with_suffix('.png'))}")
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="wl-plan", description="Solve the TO of a scenario (thesis §2.2) and save its Trajectory (.npz + .json)."
    )
    parser.add_argument("scenario", nargs="?", help=f"one of {', '.join(SCENARIOS)}")
    parser.add_argument("--all", action="store_true", help="solve every registered scenario")
    parser.add_argument("--out", type=Path, help="output file for one scenario (default <Scenario>.npz)")
    parser.add_argument("--out-dir", type=Path, default=None, help="output folder with --all (default .)")
    parser.add_argument("--plot", action="store_true", help="also write a PNG: phases, base, wheel heights, forces")
    parser.add_argument(
        "--check-dt", type=_check_dt, default=0.01, help="step of the feasibility check [s] (0.001 to 0.04; 0.01)"
    )
    parser.add_argument("--max-cpu-time", type=_positive, default=TOConfig.max_cpu_time, help="IPOPT CPU-time cap [s]")
    parser.add_argument(
        "--mass-scale",
        type=_positive,
        default=1.0,
        help="plan with this factor times the robot's mass (0.5: the thesis's half-mass plans; default 1)",
    )
    parser.add_argument("--relaxed", action="store_true", help="plan with the thesis's coarse TO (relaxed_config)")
    parser.add_argument(
        "--initial-guess",
        type=Path,
        default=None,
        help="start IPOPT from this Trajectory (.npz, of the same gait; one SCENARIO only) instead of the heuristic",
    )
    parser.add_argument("--verbose", action="store_true", help="print IPOPT's iterations")
    args = parser.parse_args(argv)
    if args.all == (args.scenario is not None):
        parser.error("give one SCENARIO or --all")
    # every output is checked before the build and solve (~13 s a scenario)
    if args.all:
        if args.out is not None:
            parser.error("--out is for one SCENARIO; give --out-dir with --all")
        args.out_dir = args.out_dir or Path(".")
        problem = check_writable(args.out_dir, folder=True)
        if problem:
            parser.error(f"argument --out-dir: cannot write the trajectories to {str(args.out_dir)!r}: {problem}")
    else:
        if args.out_dir is not None:
            parser.error("--out-dir is for --all; give --out with one SCENARIO")
        args.out = args.out or Path(f"{args.scenario}.npz")
        problem = check_writable(args.out)
        if problem:
            parser.error(f"argument --out: cannot write the trajectory to {str(args.out)!r}: {problem}")
    if args.initial_guess is not None:
        if args.all:
            parser.error("--initial-guess is for one SCENARIO")
        try:
            Trajectory.load(args.initial_guess)
        except (OSError, WlEnvsError) as e:
            parser.error(f"argument --initial-guess: cannot read a Trajectory from {str(args.initial_guess)!r}: {e}")
    mass = None if args.mass_scale == 1.0 else args.mass_scale * default_robot_params().total_mass
    config = (relaxed_config if args.relaxed else TOConfig)(max_cpu_time=args.max_cpu_time, mass=mass)
    try:
        if args.all:
            results = [
                _solve_one(name, args.out_dir / name, config, args.check_dt, args.plot, args.verbose)
                for name in SCENARIOS
            ]
            print(f"{sum(results)}/{len(results)} scenarios solved")
            return 0 if all(results) else 1
        ok = _solve_one(args.scenario, args.out, config, args.check_dt, args.plot, args.verbose, args.initial_guess)
        return 0 if ok else 1
    except WlEnvsError as e:
        print(f"wl-plan: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
