"""Cold-process wall time of ``wl-plan`` on every registered scenario, against TOWR's.

Each scenario is planned by a new ``python -m planners.cli <name>`` process (one core:
``OMP_NUM_THREADS=1``), its wall time measured from outside, three ways:

- ``first``: a new, empty cache folder (``$WL_ENVS_CACHE``): the kernels' local derivatives
  compiled (`wl_envs.codegen`), the NLP built and stored (`planners.to.nlp_cache`): a user's
  first call;
- ``cached``: again, with that cache: the NLP loaded, the compiled libraries loaded (the
  issue's "cold process, disk cache warm"); started from the learned warm start where a shipped
  checkpoint covers the scenario (Drive, TrotForward);
- ``cached_heuristic``: the same, from the heuristic start (``--no-learned-start``);
- ``uncached``: no NLP cache, no compiled code and no learned start (``WL_ENVS_NLP_CACHE=0
  WL_ENVS_NO_CODEGEN=1 --no-learned-start``): the NLP built in the process and its derivatives
  evaluated in casadi's VM, as before the cache (the baseline of the ratio).

The process's own figures (build, IPOPT setup, solve, iterations) come from the plan it saves.
TOWR (the thesis's C++ TO) solved comparable motions on this machine in 0.6-1.7 s.

Writes ``results/wl_plan_timing.{json,md}`` (``--name`` another stem). Run: ``python
benchmarks/wl_plan_timing.py [--scenarios A,B] [--modes cached,cached_heuristic]`` (about 15
minutes for all).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from wl_envs.files import atomic_write
from wl_envs.scenarios import SCENARIOS

TOWR_S = (0.6, 1.7)
MODES = ("first", "cached", "cached_heuristic", "uncached")


def _run(name: str, cache: Path, out: Path, mode: str) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", WL_ENVS_CACHE=str(cache))
    env.pop("WL_ENVS_NO_CODEGEN", None)
    env.pop("WL_ENVS_NLP_CACHE", None)
    extra = []
    if mode == "uncached":
        env.update(WL_ENVS_NLP_CACHE="0", WL_ENVS_NO_CODEGEN="1")
        extra = ["--no-learned-start"]
    elif mode == "cached_heuristic":
        extra = ["--no-learned-start"]
    target = out / f"{name}_{mode}.npz"
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-W", "ignore", "-m", "planners.cli", name, "--out", str(target), *extra],
        env=env,
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - t0
    row = {"scenario": name, "mode": mode, "wall_s": round(wall, 2), "ok": proc.returncode == 0}
    meta_path = target.with_suffix(".json")
    if proc.returncode == 0 and meta_path.exists():
        st = json.loads(meta_path.read_text())["solver"]
        row.update(
            status=st["status"],
            iterations=st["iterations"],
            initial_guess=json.loads(meta_path.read_text()).get("initial_guess", ""),
            build_s=round(st["nlp_build_s"], 2),
            setup_s=round(st["solver_setup_s"], 2),
            solve_s=round(st["solve_time_s"], 2),
            function_s=round(st["function_time_s"], 2),
            check_s=round(st.get("check_time_s", float("nan")), 2),
        )
    else:
        row["error"] = (proc.stdout + proc.stderr).strip().splitlines()[-1:]
    return row


def _table(rows: list[dict]) -> str:
    by = {(r["scenario"], r["mode"]): r for r in rows}
    names = list(dict.fromkeys(r["scenario"] for r in rows))
    lines = [
        "# Cold-process `wl-plan` wall time (`benchmarks/wl_plan_timing.py`)",
        "",
        "One new process per plan, one core; wall time from outside the process [s]. `first`: empty cache "
        "(kernels compiled, NLP built and stored); `cached`: the same cache, warm, from the learned warm start where "
        "a shipped checkpoint covers the scenario; `cached, heuristic start`: the same from the heuristic; "
        "`uncached`: no NLP cache, no compiled code, no learned start (the NLP built in the process, casadi's VM). "
        f"TOWR: {TOWR_S[0]}-{TOWR_S[1]} s.",
        "",
        "| scenario | first [s] | cached [s] | cached, heuristic start [s] | uncached [s] | uncached / cached "
        "| cached: start, build / setup / solve [s] | iterations (heuristic) | status |",
        "|---|---|---|---|---|---|---|---|---|",
    ]

    def wall(row: dict) -> str:
        if not row:
            return "—"  # a mode not run (--modes)
        return f"{row.get('wall_s', '')}{'' if row.get('ok') else ' (failed)'}"

    for name in names:
        f, c, h, u = (by.get((name, m), {}) for m in MODES)
        ratio = f"{u['wall_s'] / c['wall_s']:.1f}x" if c.get("ok") and u.get("ok") else ""
        parts = (
            f"{c.get('initial_guess', '')}, {c.get('build_s', '')} / {c.get('setup_s', '')} / {c.get('solve_s', '')}"
            if c.get("ok")
            else ""
        )
        lines.append(
            f"| {name} | {wall(f)} | {wall(c)} | {wall(h)} | {wall(u)} | {ratio} | {parts} | "
            f"{c.get('iterations', '')} ({h.get('iterations', '')}) | {c.get('status', c.get('error', ''))} |"
        )
    lines += [
        "",
        "Where a cached plan's time goes [s] (`cached`, from the plan's own figures): *rest* is the wall time less "
        "the parts named, that is the interpreter and its imports, the learned start, the coarse-grid dynamics "
        "report and writing the file; *functions* IPOPT's calls of the NLP's functions (the assembled derivatives, "
        "`planners/to/assembly.py`), *IPOPT* the rest of the solve (its linear algebra, MUMPS's factorizations "
        "most of it).",
        "",
        "| scenario | wall | rest | NLP load | IPOPT setup | solve: functions | solve: IPOPT | check | iterations "
        "| per iteration [ms] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in names:
        c = by.get((name, "cached"), {})
        if not (c.get("ok") and "solve_s" in c):
            continue
        named = c["build_s"] + c["setup_s"] + c["solve_s"] + c["check_s"]
        per = 1e3 * c["solve_s"] / max(1, c["iterations"])
        lines.append(
            f"| {name} | {c['wall_s']:.2f} | {c['wall_s'] - named:.2f} | {c['build_s']:.2f} | {c['setup_s']:.2f} "
            f"| {c['function_s']:.2f} | {c['solve_s'] - c['function_s']:.2f} | {c['check_s']:.2f} | "
            f"{c['iterations']} | {per:.0f} |"
        )
    cached = [by[(n, "cached")]["wall_s"] for n in names if by.get((n, "cached"), {}).get("ok")]
    if cached:
        within = sum(t <= TOWR_S[1] for t in cached)
        lines += [
            "",
            f"Cached: median {statistics.median(cached):.2f} s, {within} of {len(cached)} scenarios within TOWR's "
            f"{TOWR_S[1]} s.",
        ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated names (default: all)")
    parser.add_argument("--out", type=Path, default=Path("results"), help="output folder (default results/)")
    parser.add_argument(
        "--modes",
        default=",".join(MODES),
        help=f"comma-separated, of {', '.join(MODES)} (default: all; the cached modes need their cache: "
        "`first` runs before them all the same, its row left out)",
    )
    parser.add_argument("--name", default="wl_plan_timing", help="the output files' stem (default wl_plan_timing)")
    args = parser.parse_args(argv)
    names = [n.strip() for n in args.scenarios.split(",") if n.strip()]
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown:
        parser.error(f"unknown scenario(s) {unknown}; valid: {', '.join(SCENARIOS)}")
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    if not modes or any(m not in MODES for m in modes):
        parser.error(f"--modes {args.modes!r}: give a comma list of {', '.join(MODES)}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            cache = Path(tmp) / f"cache_{name}"
            for mode in MODES:
                if mode not in modes and not (mode == "first" and {"cached", "cached_heuristic"} & set(modes)):
                    continue
                row = _run(name, cache, Path(tmp), mode)
                if mode not in modes:
                    continue
                rows.append(row)
                print(json.dumps(row), flush=True)
    result = {"towr_s": TOWR_S, "rows": rows}
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write(args.out / f"{args.name}.json", json.dumps(result, indent=1) + "\n")
    atomic_write(args.out / f"{args.name}.md", _table(rows))
    print(_table(rows))
    return result


if __name__ == "__main__":
    main()
