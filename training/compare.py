"""Compare path-smoothing methods on scenarios and reproduce the paper's Table 2.

``uav-spline compare [--scenarios DIR|FILE|SUITE] [--methods a,b,...] [--seeds N] [--out DIR]
[--workers W]`` solves every scenario x method x seed (seeds ``0 .. N-1``) in parallel worker
processes and writes, under ``--out``:

* ``results.csv`` — one row per scenario x method x seed (:data:`training.report.COLUMNS`),
  rewritten atomically after each finished run, so it never holds a half-written row;
* ``solutions/<scenario>__<method>__seed<N>.json`` — the solution files (DESIGN.md format);
* ``results.md`` — the Table-2-style summary (also printed) and J per scenario;
* ``figures/<scenario>__paths.png`` (top and side view, raw polyline and every method's path),
  ``figures/<scenario>__curvature.png`` (curvature along arc length against kappa_max) and
  ``figures/convergence.png`` (best J of the GA, CMA-ES and random search), for seed 0.

A run whose solution file exists, reads back and was made from the same inputs (scenario,
raw track, solver settings and seed: :func:`inputs_digest`) is skipped, its row rebuilt from
the file if missing; so rerunning an interrupted sweep with the same ``--out`` finishes only
what is missing. The default (no arguments) is the ``default``
suite (``paper5`` plus the fixed layouts) with every available method. Methods whose optional
requirements are missing (:class:`agents.registry.SolverUnavailable`) are left out of the
default list with a logged note.
"""

from __future__ import annotations

import argparse
import hashlib
import logging
import os
import re
import sys
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from agents.registry import SolverUnavailable, make_solver, registered_methods
from agents.solver import Solver
from training.arguments import positive_int
from training.errors import InputError, check_output
from training.interrupts import sigint_ignored, sigterm_as_interrupt
from training.report import format_markdown, read_rows, row_from_solution, row_key, write_rows
from uav_spline_env.config import CostConfig, SplineConfig
from uav_spline_env.evaluation import evaluate, warm_up
from uav_spline_env.io import write_text_atomic
from uav_spline_env.planner import PlanningError
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import SUITES, scenario_sources
from uav_spline_env.solution import Solution, read_solution, write_solution
from uav_spline_env.world import Scenario

__all__ = ["Task", "add_arguments", "resolve_methods", "run", "solve_task"]

logger = logging.getLogger(__name__)

DEFAULT_OUT = Path("runs/compare")
#: Methods whose convergence history is plotted.
SEARCH_METHODS = ("ga", "cmaes", "random")
_BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass(frozen=True)
class Task:
    """One run: a method on a scenario with a seed.

    Attributes
    ----------
    scenario : Scenario
    waypoints : ndarray, shape (W, 3)
        The raw track, planned once in the main process (workers do not replan).
    method : str
    seed : int
    solution_path : str
        Where the worker writes the solution file.
    inputs : str
        :func:`inputs_digest` of the run, stored in its solution file.
    """

    scenario: Scenario
    waypoints: np.ndarray
    method: str
    seed: int
    solution_path: str
    inputs: str


def inputs_digest(scenario: Scenario, waypoints: np.ndarray, solver: Solver, seed: int) -> str:
    """Digest of everything a run's result depends on but the code: the scenario, its raw
    track, the spline and cost settings, the solver's configuration (and the files it loads,
    such as a trained policy) and the seed."""
    h = hashlib.sha256()
    for part in (repr(scenario), repr(SplineConfig()), repr(CostConfig()), repr(solver),
                 getattr(solver, "fingerprint", ""), str(seed)):
        h.update(part.encode())
        h.update(b"\0")
    h.update(np.ascontiguousarray(waypoints, dtype=float).tobytes())
    return h.hexdigest()[:16]


def solve_task(task: Task) -> dict[str, object]:
    """Solve one task (in a worker process), write its solution file, return its CSV row."""
    problem = Problem(task.scenario, task.waypoints)
    warm_up()  # kernels compiled or loaded before the solver's clock starts
    solution = make_solver(task.method).solve(problem, seed=task.seed)
    write_solution(task.solution_path, replace(solution, inputs=task.inputs))
    return row_from_solution(solution)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``compare`` options to a (sub)parser."""
    parser.add_argument("--scenarios", default="default",
                        help="folder of scenario JSON files, one file, or a suite name "
                             f"({', '.join(sorted(SUITES))}; default: default)")
    parser.add_argument("--methods", default=None,
                        help="comma-separated method names (default: every available method)")
    parser.add_argument("--seeds", type=positive_int, default=1,
                        help="number of seeds, run as 0 .. N-1 (default 1)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help=f"output folder (default {DEFAULT_OUT})")
    parser.add_argument("--workers", type=positive_int, default=os.cpu_count() or 1,
                        help="worker processes (default: the machine's cores)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")


def resolve_methods(spec: str | None) -> list[str]:
    """Method names from ``--methods`` (validated), or every available method.

    Raises
    ------
    InputError
        An unknown or unavailable method was asked for by name.
    """
    registered = registered_methods()
    if spec is None:
        methods = []
        for name in registered:
            try:
                make_solver(name)
            except SolverUnavailable as exc:
                logger.warning("leaving out method %r: %s", name, exc)
                continue
            methods.append(name)
        return methods
    methods = [m.strip() for m in spec.split(",") if m.strip()]
    if not methods:
        raise InputError("--methods: no method given")
    for name in methods:
        if name not in registered:
            raise InputError(f"--methods: unknown method {name!r}; choose from "
                             f"{', '.join(registered)}")
        try:
            make_solver(name)
        except SolverUnavailable as exc:
            raise InputError(f"--methods: method {name!r} is unavailable: {exc}") from None
    return list(dict.fromkeys(methods))


def _file_stem(name: str) -> str:
    """A scenario or method name made safe for a file name, and unique: a name that had to be
    changed (other characters, or longer than 64) gets a digest of itself appended, so
    ``"a b"`` and ``"a_b"`` do not share files."""
    # A leading dot would hide the file from `ls` and glob("*").
    stem = re.sub(r"[^A-Za-z0-9_.+-]", "_", name)[:64]
    stem = "_" + stem[1:] if stem.startswith(".") else stem
    if stem == name:
        return stem
    return f"{stem}-{hashlib.sha256(name.encode()).hexdigest()[:8]}"


def solution_file(out: Path, scenario: str, method: str, seed: int) -> Path:
    """``<out>/solutions/<scenario>__<method>__seed<N>.json``."""
    return out / "solutions" / f"{_file_stem(scenario)}__{_file_stem(method)}__seed{seed}.json"


def task_key(task: Task) -> tuple[str, str, int]:
    """``(scenario, method, seed)``, as :func:`training.report.row_key` of its row."""
    return task.scenario.name, task.method, task.seed


def _read(task: Task) -> Solution | None:
    """The task's solution file if it reads back and was written for the same inputs (a
    scenario edited since, or another setting, means the run is redone)."""
    path = Path(task.solution_path)
    if not path.is_file():
        return None
    try:
        sol = read_solution(path)
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    return sol if sol.inputs == task.inputs else None


def _finished(task: Task) -> Solution | None:
    """:func:`_read`, and only if its J and metrics are those of its curve (an edited file,
    or one from code that scores differently, is redone too): a run that can be reused."""
    sol = _read(task)
    if sol is None:
        return None
    same = evaluate(Problem(task.scenario, task.waypoints), sol.spline) == sol.evaluation
    return sol if same else None


def _recover_rows(
    tasks: list[Task],
    rows: dict[tuple[str, str, int], dict[str, object]],
    finished: dict[tuple[str, str, int], Solution],
) -> int:
    """Add the rows of finished runs (``finished``, by :func:`task_key`) whose row is missing;
    how many.

    A run finishes in its worker by writing the solution file (atomically); its row reaches
    ``results.csv`` in the main process. A run that finished as the sweep was interrupted
    therefore has its file but no row: the row is rebuilt from the file rather than re-run.
    """
    recovered = 0
    for task in tasks:
        key = task_key(task)
        if key not in rows and key in finished:
            rows[key] = row_from_solution(finished[key])
            recovered += 1
    return recovered


def _run_tasks(
    pending: list[Task],
    rows: dict[tuple[str, str, int], dict[str, object]],
    csv_path: Path,
    workers: int,
    total: int,
) -> list[str]:
    """Run the pending tasks, saving each finished row at once; return failure messages."""
    from tqdm import tqdm

    failures: list[str] = []
    bar = tqdm(total=total, initial=total - len(pending), desc="compare", unit="run",
               file=sys.stderr, disable=None, dynamic_ncols=True)

    def finish(task: Task, row: dict[str, object] | None, error: str | None) -> None:
        if error is not None:
            msg = f"{task.scenario.name} / {task.method} / seed {task.seed}: {error}"
            logger.error("run failed: %s", msg)
            failures.append(msg)
        else:
            rows[row_key(row)] = row
            write_rows(csv_path, rows.values())
        bar.update()

    try:
        with sigterm_as_interrupt():
            if workers == 1 or len(pending) <= 1:
                for task in pending:
                    finish(*_solve_caught(task))
            else:
                _run_in_pool(pending, workers, finish)
    except KeyboardInterrupt:
        # Also the runs whose file was written just before the interrupt but whose result had
        # not reached this process yet, and a row whose CSV write the interrupt cut short:
        # results.csv then matches solutions/.
        written = {task_key(t): sol for t in pending if (sol := _read(t)) is not None}
        _recover_rows(pending, rows, written)
        write_rows(csv_path, rows.values())
        raise
    finally:
        bar.close()
    return failures


def _solve_caught(task: Task) -> tuple[Task, dict[str, object] | None, str | None]:
    """``(task, row, None)``, or ``(task, None, message)``: one failed run must not stop the
    sweep."""
    try:
        return task, solve_task(task), None
    except Exception as exc:  # noqa: BLE001
        return task, None, f"{type(exc).__name__}: {exc}"


def _run_in_pool(pending: list[Task], workers: int, finish) -> None:
    """The tasks in worker processes, ``finish(task, row, error)`` called as each completes.

    On Ctrl-C or SIGTERM the workers are stopped at once — the queued runs are not worked
    through and thrown away — and the runs in flight leave nothing behind (a solution file is
    renamed into place only when complete; stray temporary files are removed). Finished runs
    were recorded as they came.
    """
    with _single_threaded_blas():
        with sigint_ignored():
            # Ctrl-C reaches the whole process group: only this process acts on it (it stops
            # the pool). Workers started while SIGINT is ignored keep ignoring it, from the
            # first instruction of their start-up on, so they print no tracebacks of their own.
            pool = get_context("spawn").Pool(min(workers, len(pending)))
        try:
            for result in pool.imap_unordered(_solve_caught, pending):
                finish(*result)
        except BaseException:
            pool.terminate()
            pool.join()
            for folder in {Path(t.solution_path).parent for t in pending}:
                for tmp in folder.glob(".*.tmp"):
                    tmp.unlink(missing_ok=True)
            raise
        pool.close()
        pool.join()


@contextmanager
def _single_threaded_blas() -> Iterator[None]:
    """Environment for worker processes started inside: one BLAS / OpenMP thread each.

    The workers already run in parallel; threaded BLAS on the solvers' tiny matrices (scipy's
    L-BFGS-B above all) only adds synchronisation, up to 100x slower on a loaded machine.
    Spawned workers read these variables when they import numpy; this process is unaffected.
    """
    saved = {k: os.environ.get(k) for k in _BLAS_THREAD_VARS}
    for k in _BLAS_THREAD_VARS:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _figures(
    out: Path,
    problems: dict[str, Problem],
    tasks: list[Task],
    finished: dict[tuple[str, str, int], Solution],
) -> None:
    """The figures of the runs reused (``finished``) or run now (a failed run's file is left
    out)."""
    from training.figures import convergence_figure, curvature_figure, paths_figure

    fig_dir = out / "figures"
    done = dict(finished)
    for t in tasks:
        if task_key(t) not in done and (sol := _read(t)) is not None:
            done[task_key(t)] = sol
    histories: dict[str, dict[str, tuple]] = {}
    for name, problem in problems.items():
        sols = {m: sol for (s, m, seed), sol in done.items() if s == name and seed == 0}
        if not sols:
            continue
        stem = _file_stem(name)
        paths_figure(problem.scenario, problem.waypoints, sols, fig_dir / f"{stem}__paths.png")
        curvature_figure(name, sols, problem.cost_config.limits.kappa_max_per_m,
                         fig_dir / f"{stem}__curvature.png")
        searches = {}
        for m in SEARCH_METHODS:
            runs = tuple(sol for (s, method, _), sol in sorted(done.items(), key=lambda kv: kv[0])
                         if s == name and method == m)
            if runs:
                searches[m] = runs
        if searches:
            histories[name] = searches
    if histories:
        convergence_figure(histories, fig_dir / "convergence.png")


def plan_scenarios(pairs: Sequence[tuple[Scenario, str]]) -> dict[str, Problem]:
    """A problem per ``(scenario, source)`` pair, by scenario name; a planner error names
    the source (the file) it came from."""
    problems = {}
    for s, source in pairs:
        try:
            problems[s.name] = Problem.from_scenario(s)
        except PlanningError as exc:
            raise PlanningError(f"{source}: {exc}") from None
    return problems


def run(args: argparse.Namespace) -> int:
    """Run the comparison (the ``compare`` subcommand); returns the exit status."""
    pairs = scenario_sources(str(args.scenarios), "--scenarios")
    scenarios = [s for s, _ in pairs]
    methods = resolve_methods(args.methods)
    if not methods:
        raise InputError("--methods: no method is available")
    seeds = int(args.seeds)
    out = Path(args.out)
    check_output(out, "--out", folder=True)
    for name, folder in (("results.csv", False), ("results.md", False), ("solutions", True),
                         ("figures", True)):
        if (out / name).exists():  # what a run over an old one writes into
            check_output(out / name, "--out", folder=folder)
    # Plan once here: planner errors surface before anything is written, and workers never
    # replan.
    problems = plan_scenarios(pairs)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out: cannot create {out} ({exc.strerror or exc})") from None
    csv_path = out / "results.csv"
    rows = read_rows(csv_path)
    solvers = {m: make_solver(m) for m in methods}  # for the digests: built once per method
    tasks = [Task(s, problems[s.name].waypoints, m, seed, str(solution_file(out, s.name, m, seed)),
                  inputs_digest(s, problems[s.name].waypoints, solvers[m], seed))
             for s in scenarios for m in methods for seed in range(seeds)]
    finished = {task_key(t): sol for t in tasks if (sol := _finished(t)) is not None}
    pending = [t for t in tasks if task_key(t) not in finished]
    # Rows of runs to redo (stale, damaged or missing files) go now: a failed redo must not
    # leave the old result standing.
    stale = [rows.pop(task_key(t)) for t in pending if task_key(t) in rows]
    recovered = _recover_rows(tasks, rows, finished)
    if recovered or stale:
        write_rows(csv_path, rows.values())
    if recovered:
        logger.info("compare: %d finished runs recovered from their solution files", recovered)
    logger.info("compare: %d runs, %d already done, %d to do", len(tasks),
                len(tasks) - len(pending), len(pending))
    failures = _run_tasks(pending, rows, csv_path, int(args.workers), len(tasks))
    # Rows as the tasks are ordered (scenario, method, seed), not as the workers finished
    # them; rows of other runs in the file stay first, in their order. Also without new
    # rows: a damaged line read is dropped from the file.
    order = {task_key(t): i for i, t in enumerate(tasks)}
    rows = dict(sorted(rows.items(), key=lambda kv: (kv[0] in order, order.get(kv[0], 0))))
    write_rows(csv_path, rows.values(), if_changed=True)

    wanted = {task_key(t) for t in tasks}
    selected = [r for k, r in rows.items() if k in wanted]
    text = format_markdown(selected, methods, [s.name for s in scenarios], seeds)
    write_text_atomic(out / "results.md", text)
    if not args.no_figures:
        with warnings.catch_warnings():
            # A name in a script the font lacks (emoji, CJK) is drawn as boxes; a warning per
            # character and figure would bury the results on the console.
            warnings.filterwarnings("ignore", message="Glyph .* missing from",
                                    category=UserWarning)
            _figures(out, problems, tasks, finished)
    print(text, end="")
    print(f"\nwrote {csv_path}, {out / 'results.md'} and {len(tasks) - len(failures)} solution "
          f"files ({len(tasks) - len(pending)} reused) under {out}")
    for msg in failures:
        print(f"uav-spline compare: run failed: {msg}", file=sys.stderr)
    return 1 if failures else 0
