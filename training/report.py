"""The comparison's results table: CSV rows, and the Table-2-style summary (paper section 4).

``results.csv`` holds one row per scenario x method x seed (:data:`COLUMNS`); the summary gives
per method the mean of each metric over all its rows with a 95 % confidence interval
(Student-t, ``t_{0.975, n-1} s / sqrt(n)``), the collision-free rate, and the change of the
mean against the ``chord`` method's mean in percent.
"""

from __future__ import annotations

import csv
import io
import logging
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats

from uav_spline_env.cost import TERMS
from uav_spline_env.io import write_text_atomic
from uav_spline_env.solution import Solution

__all__ = [
    "COLUMNS",
    "MethodSummary",
    "format_markdown",
    "read_rows",
    "row_from_solution",
    "row_key",
    "summarize",
    "write_rows",
]

logger = logging.getLogger(__name__)

#: The characters ``errors="surrogateescape"`` reads undecodable bytes as.
_UNDECODED = re.compile("[\udc80-\udcff]")

_METRICS = (
    "length_m",
    "max_curvature_per_m",
    "straightness_ratio",
    "min_clearance_m",
    "collision_free",
    "inside_bounds",
    "max_speed_mps",
    "max_accel_mps2",
)

#: Columns of ``results.csv``. ``cost_total`` is J; ``cost_<term>`` are the unweighted
#: normalised terms of :data:`uav_spline_env.cost.TERMS`.
COLUMNS: tuple[str, ...] = (
    ("scenario", "method", "seed")
    + _METRICS
    + ("compute_time_s", "evaluations", "cost_total")
    + tuple(f"cost_{t}" for t in TERMS)
)

_BOOL = {"collision_free", "inside_bounds"}
_INT = {"seed", "evaluations"}
_STR = {"scenario", "method"}

#: Table-2 columns: (row field, header, decimals).
_TABLE = (
    ("length_m", "Path length (m)", 1),
    ("max_curvature_per_m", "Max curvature (1/m)", 4),
    ("compute_time_s", "Compute time (s)", 3),
    ("straightness_ratio", "Straightness ratio", 4),
    ("cost_total", "J", 2),
)
_CHANGE = (("length_m", "length"), ("max_curvature_per_m", "max curv."),
           ("straightness_ratio", "SR"), ("cost_total", "J"))


def row_key(row: Mapping[str, object]) -> tuple[str, str, int]:
    """``(scenario, method, seed)`` of a row."""
    return str(row["scenario"]), str(row["method"]), int(row["seed"])  # type: ignore[arg-type]


def row_from_solution(solution: Solution) -> dict[str, object]:
    """The ``results.csv`` row of a solution (typed values, keys :data:`COLUMNS`)."""
    m = solution.evaluation.metrics.as_dict()
    row: dict[str, object] = {
        "scenario": solution.scenario,
        "method": solution.method,
        "seed": int(solution.seed or 0),
    }
    for name in _METRICS:
        row[name] = bool(m[name]) if name in _BOOL else float(m[name])
    row["compute_time_s"] = float(solution.compute_time_s)
    row["evaluations"] = int(solution.evaluations)
    row["cost_total"] = float(solution.evaluation.total)
    for t in TERMS:
        row[f"cost_{t}"] = float(solution.evaluation.terms[t])
    return row


def _parse(name: str, text: str) -> object:
    if name in _STR:
        return text
    if name in _BOOL:
        return text.strip().lower() == "true"
    if name in _INT:
        return int(text)
    return float(text)


def read_rows(path: str | os.PathLike) -> dict[tuple[str, str, int], dict[str, object]]:
    """Rows of a ``results.csv`` by :func:`row_key`, in file order; ``{}`` if it is missing.

    Rows that lack a column, do not parse or hold undecodable bytes are skipped (compare
    rebuilds them from their solution files, or runs them again).
    """
    path = Path(path)
    rows: dict[tuple[str, str, int], dict[str, object]] = {}
    if not path.is_file():
        return rows
    # An undecodable byte becomes a lone surrogate (U+DC80-U+DCFF, which no valid UTF-8
    # gives): its row is dropped below, not kept under a name no run has.
    with open(path, newline="", encoding="utf-8", errors="surrogateescape") as fh:
        reader = csv.DictReader(fh)
        while True:
            try:
                raw = next(reader)
            except StopIteration:
                break
            except csv.Error as exc:  # e.g. a field over the csv module's size limit
                logger.warning("%s: a row near line %d skipped (%s)", path, reader.line_num,
                               exc)
                continue
            try:
                row = {name: _parse(name, raw[name]) for name in COLUMNS}
            except (KeyError, TypeError, ValueError):
                continue
            if any(_UNDECODED.search(str(row[name])) for name in ("scenario", "method")):
                continue
            rows[row_key(row)] = row
    return rows


def _csv_cell(value: object) -> str:
    if isinstance(value, bool | np.bool_):
        return "True" if value else "False"
    if isinstance(value, float | np.floating):
        return repr(float(value))  # the repr of np.float64 is "np.float64(...)"
    return str(value)


def write_rows(
    path: str | os.PathLike,
    rows: Iterable[Mapping[str, object]],
    columns: Sequence[str] = COLUMNS,
    *,
    if_changed: bool = False,
) -> None:
    """Write rows as CSV atomically (:func:`uav_spline_env.io.write_text_atomic`); with
    ``if_changed``, only when the file does not already hold exactly that text."""
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_csv_cell(row[name]) for name in columns])
    text = buffer.getvalue()
    if if_changed:
        try:
            if Path(path).read_bytes() == text.encode():
                return
        except OSError:
            pass
    write_text_atomic(path, text)


@dataclass(frozen=True)
class MethodSummary:
    """Aggregates of one method over its rows.

    Attributes
    ----------
    method : str
    n : int
        Number of rows (scenarios x seeds).
    mean, half_width : dict of str to float
        Mean and 95 % t-interval half-width per numeric column (NaN half-width for ``n < 2``).
    collision_free_rate : float
        Share of collision-free rows, in [0, 1].
    inside_bounds_rate : float
        Share of rows whose curve stays inside the airspace, in [0, 1].
    """

    method: str
    n: int
    mean: dict[str, float]
    half_width: dict[str, float]
    collision_free_rate: float
    inside_bounds_rate: float


def _mean_ci(values: Sequence[float]) -> tuple[float, float]:
    x = np.asarray(values, dtype=float)
    if len(x) == 0:
        return float("nan"), float("nan")
    if len(x) < 2 or not np.isfinite(x).all():
        # No interval for one value, nor for an infinite one (min clearance without obstacles).
        return float(x.mean()), float("nan")
    half = stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x))
    return float(x.mean()), float(half)


def summarize(rows: Iterable[Mapping[str, object]], methods: Sequence[str]) -> list[MethodSummary]:
    """One :class:`MethodSummary` per method (in ``methods`` order) that has rows."""
    by_method: dict[str, list[Mapping[str, object]]] = {}
    for row in rows:
        by_method.setdefault(str(row["method"]), []).append(row)
    numeric = [c for c in COLUMNS if c not in _STR | _BOOL | {"seed"}]
    out = []
    for method in methods:
        group = by_method.get(method)
        if not group:
            continue
        mean, half = {}, {}
        for col in numeric:
            mean[col], half[col] = _mean_ci([float(r[col]) for r in group])  # type: ignore[arg-type]
        rate = float(np.mean([bool(r["collision_free"]) for r in group]))
        inside = float(np.mean([bool(r["inside_bounds"]) for r in group]))
        out.append(MethodSummary(method, len(group), mean, half, rate, inside))
    return out


def _fmt(mean: float, half: float, decimals: int) -> str:
    if not math.isfinite(mean):
        return "-"
    if not math.isfinite(half):
        return f"{mean:.{decimals}f}"
    return f"{mean:.{decimals}f} ± {half:.{decimals}f}"


def _md_cell(value: object) -> str:
    # A scenario name may hold '|' or a line break, which would end the cell or the row.
    return " ".join(str(value).replace("|", "\\|").split())


def _table(header: Sequence[str], body: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(_md_cell(c) for c in r) + " |" for r in body]
    return lines


def format_markdown(
    rows: Sequence[Mapping[str, object]],
    methods: Sequence[str],
    scenarios: Sequence[str],
    seeds: int,
) -> str:
    """``results.md``: the Table-2-style summary and the per-scenario J table.

    Parameters
    ----------
    rows : sequence of mapping
        The rows to summarise (already restricted to the run's scenarios, methods, seeds).
    methods, scenarios : sequence of str
        Display order.
    seeds : int
        Seeds per scenario (for the caption).
    """
    summaries = summarize(rows, methods)
    chord = next((s for s in summaries if s.method == "chord"), None)
    lines = [
        "# Path-smoothing comparison",
        "",
        f"{len(scenarios)} scenarios x {seeds} seed(s). Mean over scenarios and seeds with a "
        "95 % Student-t interval; collision-free: share of runs whose curve keeps the buffer "
        "from every obstacle (exact dense check); inside: share that stays inside the airspace"
        + ("; change: difference of the mean from chord's, %." if chord else "."),
        "",
    ]
    header = ["Method", "n"] + [h for _, h, _ in _TABLE] + ["Collision-free", "Inside"]
    if chord:
        header += [f"Δ {label} vs chord" for _, label in _CHANGE]
    body = []
    for s in summaries:
        r = [s.method, str(s.n)]
        r += [_fmt(s.mean[c], s.half_width[c], d) for c, _, d in _TABLE]
        r.append(f"{100 * s.collision_free_rate:.0f} %")
        r.append(f"{100 * s.inside_bounds_rate:.0f} %")
        if chord:
            for c, _ in _CHANGE:
                ref = chord.mean[c]
                r.append(f"{100 * (s.mean[c] - ref) / ref:+.1f} %" if ref else "-")
        body.append(r)
    lines += _table(header, body)
    # Per-scenario J (mean over seeds); '*' marks a mean over runs with a collision.
    lines += ["", "## J per scenario", "",
              "Mean J over seeds; `*`: at least one run is not collision-free.", ""]
    cells: dict[tuple[str, str], list[Mapping[str, object]]] = {}
    for row in rows:
        cells.setdefault((str(row["scenario"]), str(row["method"])), []).append(row)
    shown = [m for m in methods if any(k[1] == m for k in cells)]
    body = []
    for sc in scenarios:
        r = [sc]
        for m in shown:
            group = cells.get((sc, m), [])
            if not group:
                r.append("-")
                continue
            J = float(np.mean([float(g["cost_total"]) for g in group]))  # type: ignore[arg-type]
            star = "" if all(bool(g["collision_free"]) for g in group) else "*"
            r.append(f"{J:.3f}{star}")
        body.append(r)
    lines += _table(["Scenario"] + shown, body)
    return "\n".join(lines) + "\n"
