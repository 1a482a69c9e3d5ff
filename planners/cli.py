"""`wl-plan`: solve the trajectory optimization of scenarios and save their Trajectory files."""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
from pathlib import Path

from planners.to.feasibility import feasibility_report, passes
from planners.to.formulation import TOConfig, relaxed_config
from planners.to.solver import plan, plan_with_fallback
from wl_envs.errors import PlanningError, WlEnvsError
from wl_envs.files import check_writable
from wl_envs.reference import reference_cache_dir, reference_key
from wl_envs.robot.params import default_robot_params
from wl_envs.scenarios import SCENARIOS, Scenario, parse_scenario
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


def _scenario(value: str) -> Scenario:
    """An argparse type: a scenario spec (`wl_envs.scenarios.parse_scenario`), validated here."""
    try:
        return parse_scenario(value)
    except WlEnvsError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _solve_one(
    scenario: Scenario,
    out: Path | None,
    config: TOConfig,
    plot: bool,
    verbose: bool,
    initial_guess: Path | None = None,
    learned: bool = True,
) -> bool:
    """Plan `scenario` and save it at `out` (None: in the on-demand cache, under its key)."""
    name = scenario.name
    if out is None:
        out = reference_cache_dir() / (reference_key(scenario, default_robot_params(), config) + ".npz")
        out.parent.mkdir(parents=True, exist_ok=True)
    try:
        if initial_guess is None:  # the heuristic, else the nearest shipped reference
            result = plan_with_fallback(scenario, config=config, verbose=verbose, learned=learned)
        else:
            result = plan(scenario, config=config, verbose=verbose, initial_guess=Trajectory.load(initial_guess))
    except PlanningError as e:
        print(f"{name}: FAILED ({e.status}): {e}")
        if e.trajectory is not None:  # a converged or capped plan that fails the check: kept to look at
            failed = e.trajectory.save(out.with_name(out.stem + ".failed"))
            print(f"  its last iterate, checked: {failed} (--initial-guess takes it)")
        return False
    check_dt = config.check_dt
    reports = result.trajectory.meta["feasibility"]  # the check it passed; then the two usual grids
    for dt in (0.01, 0.04):
        if f"dt_{dt}" not in reports:  # (setdefault would compute the check the plan passed again)
            # the coarse grid is there for its dynamics (the thesis's check at the points): its
            # joint speeds after IK would repeat the fine grid's, at 0.3 s of a cold trot plan
            reports[f"dt_{dt}"] = feasibility_report(result, dt, speeds=None if dt < 0.04 else False)
    fine, coarse = reports[f"dt_{check_dt}"], reports["dt_0.04"]
    # where IPOPT started: the learned start, the gait's heuristic, the nearest shipped reference, or the
    # trajectory given (its file)
    if initial_guess is not None:
        result.trajectory.meta["initial_guess"] = Path(initial_guess).name
    path = result.trajectory.save(out)
    st = result.stats
    ok = passes(fine)
    print(
        f"{name}: {st['status']}{' (accepted at the cap: checked)' if st.get('accepted_at_cap') else ''}, "
        f"{st['iterations']} iterations, solve {st['solve_time_s']:.2f} s "
        f"(build {st['build_time_s']:.1f} s), {st['n_variables']} variables, {st['n_constraints']} constraints"
    )
    print(
        f"  check ({check_dt} s grid) {'passes' if ok else 'FAILS'}: "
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
    # one BLAS thread unless the caller set it: the BLAS under IPOPT's MUMPS otherwise runs a thread
    # per core, which on this 2-core machine beside other work doubled TrotForward's solve (1.8-1.9
    # against 3.4-4.0 s, session 25; within the noise when idle). The BLAS loads with IPOPT, at the
    # first solve, so setting it here takes effect.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    parser = argparse.ArgumentParser(
        prog="wl-plan", description="Solve the TO of a scenario (thesis §2.2) and save its Trajectory (.npz + .json)."
    )
    parser.add_argument(
        "scenario",
        nargs="?",
        type=_scenario,
        help=f"one of {', '.join(SCENARIOS)}, with overrides as NAME:key=value,... (Gap:gap_width=0.3,goal_x=2.2; "
        "the keywords of make_scenario), or a .json scenario file",
    )
    parser.add_argument(
        "--cache",
        action="store_true",
        help="save the plan in the on-demand reference cache (where gym.make finds it; $WL_ENVS_CACHE) "
        "instead of --out",
    )
    parser.add_argument("--all", action="store_true", help="solve every registered scenario")
    parser.add_argument("--out", type=Path, help="output file for one scenario (default <Scenario>.npz)")
    parser.add_argument("--out-dir", type=Path, default=None, help="output folder with --all (default .)")
    parser.add_argument("--plot", action="store_true", help="also write a PNG: phases, base, wheel heights, forces")
    parser.add_argument(
        "--check-dt",
        type=_check_dt,
        default=None,
        help="step of the feasibility check a plan must pass [s] (0.001 to 0.04; default 0.01, 0.04 with --relaxed)",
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
        help="start IPOPT from this Trajectory (.npz, of the same gait; one SCENARIO only); default: the learned "
        "warm start where a shipped checkpoint's family holds the scenario, else the heuristic, and where it fails "
        "the scenario's shipped plans (planners.to.solver.plan_with_fallback)",
    )
    parser.add_argument(
        "--no-learned-start",
        action="store_true",
        help="do not start from the learned warm start (baselines/warmstart/checkpoints): the heuristic first",
    )
    parser.add_argument("--verbose", action="store_true", help="print IPOPT's iterations")
    args = parser.parse_args(argv)
    if args.all == (args.scenario is not None):
        parser.error("give one SCENARIO or --all")
    # every output is checked before the build and solve (~13 s a scenario)
    if args.all:
        if args.out is not None or args.cache:
            parser.error("--out and --cache are for one SCENARIO; give --out-dir with --all")
        args.out_dir = args.out_dir or Path(".")
        problem = check_writable(args.out_dir, folder=True)
        if problem:
            parser.error(f"argument --out-dir: cannot write the trajectories to {str(args.out_dir)!r}: {problem}")
    else:
        if args.out_dir is not None:
            parser.error("--out-dir is for --all; give --out with one SCENARIO")
        if args.cache and args.out is not None:
            parser.error("give --out or --cache, not both")
        if not args.cache:
            args.out = args.out or Path(f"{args.scenario.name}.npz")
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
    if args.check_dt is not None:
        config = dataclasses.replace(config, check_dt=args.check_dt)
    try:
        if args.all:
            learned = not args.no_learned_start
            results = [
                _solve_one(scenario, args.out_dir / name, config, args.plot, args.verbose, learned=learned)
                for name, scenario in SCENARIOS.items()
            ]
            print(f"{sum(results)}/{len(results)} scenarios solved")
            return 0 if all(results) else 1
        ok = _solve_one(args.scenario, args.out, config, args.plot, args.verbose, args.initial_guess,
                        learned=not args.no_learned_start)  # fmt: skip
        return 0 if ok else 1
    except WlEnvsError as e:
        print(f"wl-plan: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
