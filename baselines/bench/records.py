"""The benchmark's episode files: one JSON row per task in ``OUT/episodes/<key>.json``, validated
before a run resumes from them, and the tables' ``episodes.csv`` / ``episodes.parquet``."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import pandas as pd

from baselines.bench.episode import KEY
from wl_envs.files import atomic_write

NUMERIC = ("tracking_error_m", "orientation_error_rad", "wheel_error_m", "max_error_m", "coverage")
"""Columns an ``ok`` row must hold as finite numbers."""


def validate_row(row: object, stem: str) -> str:
    """Why the row read from ``<stem>.json`` cannot be trusted ("" when it can)."""
    if not isinstance(row, dict):
        return f"not a JSON object but {type(row).__name__}"
    missing = [k for k in [*KEY, "status"] if k not in row]
    if missing:
        return f"missing {', '.join(missing)}"
    if row["status"] not in ("ok", "failed"):
        return f"status {row['status']!r} is neither 'ok' nor 'failed'"
    if not isinstance(row["seed"], int) or isinstance(row["seed"], bool):
        return f"seed {row['seed']!r} is not an integer"
    key = "__".join(str(row[k]) for k in KEY)
    if key != stem:
        return f"its fields make the key {key!r}, not its file name's"
    if row["status"] == "ok":
        for col in NUMERIC:
            v = row.get(col)
            if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
                return f"{col} = {v!r} is not a finite number"
        if not 0.0 <= row["coverage"] <= 1.0:
            return f"coverage {row['coverage']} outside [0, 1]"
        if not isinstance(row.get("success"), bool):
            return f"success {row.get('success')!r} is not a boolean"
    return ""


def scan(episodes: Path) -> tuple[dict[str, dict], list[str]]:
    """The trusted rows of `episodes` by key, and one message per file set aside.

    Untrusted files (unreadable, not a row, a key that does not match the file name, non-finite
    scores) are renamed to ``<name>.invalid`` so that their tasks run again; temporary files
    left by a killed write (``.*.tmp``) are removed.
    """
    rows, problems = {}, []
    for tmp in episodes.glob(".*.tmp"):
        tmp.unlink(missing_ok=True)
        problems.append(f"{tmp.name}: a temporary file of an interrupted write, removed")
    for path in sorted(episodes.glob("*.json")):
        try:
            row = json.loads(path.read_text())
            why = validate_row(row, path.stem)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            why = f"unreadable ({type(e).__name__})"
        if why:
            path.replace(path.with_name(path.name + ".invalid"))
            problems.append(f"{path.name}: {why}; set aside as {path.name}.invalid, its task runs again")
        else:
            rows[path.stem] = row
    return rows, problems


def frame(rows: dict[str, dict]) -> pd.DataFrame:
    """The rows as one table sorted by key, the key's columns first."""
    if not rows:
        return pd.DataFrame(columns=[*KEY, "status"])
    df = pd.DataFrame(list(rows.values()))
    df["seed"] = df["seed"].astype(int)
    front = [*KEY, "status"]
    return df[front + [c for c in df.columns if c not in front]].sort_values(KEY, ignore_index=True)


def load_episodes(out: Path) -> pd.DataFrame:
    """Every trusted episode row in ``out/episodes``, sorted by key."""
    rows, _ = scan(Path(out) / "episodes")
    return frame(rows)


def write_episodes(df: pd.DataFrame, out: Path) -> None:
    """``episodes.csv`` (and ``episodes.parquet`` where pyarrow is installed), atomically."""
    atomic_write(out / "episodes.csv", df.to_csv(index=False, float_format="%.6g"))
    try:
        buffer = io.BytesIO()
        df.to_parquet(buffer, index=False)
        atomic_write(out / "episodes.parquet", buffer.getvalue())
    except ImportError:
        pass


def restore(results: Path, out: Path) -> int:
    """Seed ``out`` from a published results folder, so that a run adds tasks to a committed table
    without re-running it (``wl-bench --restore results``): one episode file per row of
    ``results/episodes.parquet`` (the run directory's ``episodes/`` is not committed; the parquet
    holds every row's fields at full precision, and a field the row did not fill as NaN or null,
    as the episode wrote it), and the published figures and videos, which a later ``--publish``
    would otherwise remove. An episode file already in ``out`` is kept (it is the newer).
    Returns the number of rows written. Raises `ConfigError` where ``results`` holds no parquet."""
    from wl_envs.errors import ConfigError

    source = Path(results) / "episodes.parquet"
    if not source.is_file():
        raise ConfigError(f"--restore {results}: no {source.name} there (a folder written by `wl-bench --publish`)")
    df = pd.read_parquet(source)
    episodes = Path(out) / "episodes"
    episodes.mkdir(parents=True, exist_ok=True)
    written = 0
    for record in df.to_dict("records"):
        row = {k: _plain(v) for k, v in record.items()}
        row["seed"] = int(row["seed"])
        path = episodes / ("__".join(str(row[k]) for k in KEY) + ".json")
        if not path.exists():
            atomic_write(path, json.dumps(row) + "\n")
            written += 1
    for folder in ("figures", "videos"):
        src = Path(results) / folder
        if src.is_dir():
            for file in src.rglob("*"):
                dst = Path(out) / folder / file.relative_to(src)
                if file.is_file() and not dst.exists():
                    dst.parent.mkdir(parents=True, exist_ok=True)
                    dst.write_bytes(file.read_bytes())
    return written


def _plain(value):
    """A parquet cell as the JSON type the episode wrote (numpy scalars to Python's)."""
    return value.item() if hasattr(value, "item") else value
