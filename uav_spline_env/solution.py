"""Solutions and the solution file: one writer and one reader for every solver.

File format (JSON, DESIGN.md)::

    {"scenario": "...", "method": "...", "seed": 0, "degree": 3,
     "knots": [...], "control_points": [[x, y, z], ...],
     "metrics": {"length_m", "max_curvature_per_m", "straightness_ratio", "min_clearance_m",
                 "collision_free", "compute_time_s", "max_speed_mps", "max_accel_mps2",
                 "inside_bounds"},
     "cost": {"total": J, "terms": {"data", "curvature", "dynamics", "length", "knots",
                                    "obstacle"}},
     "evaluations": N, "history": [best J per generation or step, ...]}

``scipy.interpolate.BSpline(knots, control_points, degree)`` reproduces the curve exactly.
The file is strict JSON: JSON has no infinity, so ``min_clearance_m`` is ``null`` where
there is no obstacle to measure a clearance to (+inf in :class:`Solution`), as is an
infinite entry of ``history``; every other number is finite. ``seed`` and ``history`` are
optional extras (``history`` is empty for one-shot methods), and
so is ``inputs``, the digest ``uav-spline compare`` checks before reusing a file.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, fields

import numpy as np

from uav_spline_env.bspline import Spline
from uav_spline_env.cost import TERMS
from uav_spline_env.evaluation import Evaluation
from uav_spline_env.io import write_text_atomic
from uav_spline_env.metrics import Metrics

__all__ = ["Solution", "SolutionError", "read_solution", "write_json_atomic", "write_solution"]


@dataclass(frozen=True)
class Solution:
    """What a solver returns.

    Attributes
    ----------
    scenario : str
        Scenario name.
    method : str
        Solver name in the registry (e.g. ``"ga+refine"``).
    spline : Spline
    evaluation : Evaluation
    compute_time_s : float
        Solver wall time, s (planning and loading excluded).
    evaluations : int
        Number of J evaluations (a fit counts as part of its evaluation).
    seed : int or None
    history : tuple of float
        Best J after each generation / iteration, for convergence plots.
    inputs : str or None
        Digest of what the run depended on (scenario, raw track, settings, method, seed), set
        by ``uav-spline compare``: it reuses a solution file only when the digest still matches.
    """

    scenario: str
    method: str
    spline: Spline
    evaluation: Evaluation
    compute_time_s: float
    evaluations: int
    seed: int | None = None
    history: tuple[float, ...] = field(default_factory=tuple)
    inputs: str | None = None

    def to_dict(self) -> dict:
        """The JSON-ready solution-file mapping (strict JSON: see the module docs).

        Raises
        ------
        ValueError
            A NaN or an infinity where the format has none; the message names the field.
        """
        metrics = self.evaluation.metrics.as_dict()
        metrics["compute_time_s"] = float(self.compute_time_s)
        data = {
            "scenario": self.scenario,
            "method": self.method,
            "seed": self.seed,
            "degree": int(self.spline.degree),
            "knots": [float(v) for v in self.spline.knots],
            "control_points": [[float(v) for v in p] for p in self.spline.control_points],
            "metrics": {
                k: (bool(v) if isinstance(v, bool | np.bool_)
                    else _json_number(v, f"metrics.{k}", inf_as_null=k == "min_clearance_m"))
                for k, v in metrics.items()
            },
            "cost": {
                "total": _json_number(self.evaluation.total, "cost.total"),
                "terms": {k: _json_number(v, f"cost.terms.{k}")
                          for k, v in self.evaluation.terms.items()},
            },
            "evaluations": int(self.evaluations),
            "history": [_json_number(v, f"history[{i}]", inf_as_null=True)
                        for i, v in enumerate(self.history)],
        }
        if self.inputs is not None:
            data["inputs"] = self.inputs
        return data

    @classmethod
    def from_dict(cls, data: dict) -> Solution:
        """Inverse of :meth:`to_dict`.

        Raises
        ------
        KeyError
            A field is missing; the key names it (``"metrics.inside_bounds"``).
        ValueError
            A field of the wrong type (a number written as text, say), named in the message.
        """
        if not isinstance(data, dict):
            raise ValueError(f"top level: must be a JSON object, got {type(data).__name__}")
        for name in ("scenario", "method"):
            if not isinstance(data[name], str):
                raise ValueError(f"{name}: must be a string, got {data[name]!r}")
        m = dict(_mapping(data["metrics"], "metrics"))
        compute_time = _number(m.pop("compute_time_s", 0.0), "metrics.compute_time_s")
        if compute_time < 0:
            raise ValueError(f"metrics.compute_time_s: must be >= 0, got {compute_time!r}")
        for f in fields(Metrics):
            if f.name not in m:
                raise KeyError(f"metrics.{f.name}")
            if f.type in ("bool", bool):
                if not isinstance(m[f.name], bool):
                    raise ValueError(f"metrics.{f.name}: must be true or false, got "
                                     f"{m[f.name]!r}")
            elif f.name == "min_clearance_m":
                # null: no obstacle (+inf; files before the format was strict wrote Infinity).
                value = m[f.name]
                m[f.name] = np.inf if value is None else _number(value, f"metrics.{f.name}",
                                                                 inf_ok=True)
            else:
                m[f.name] = _number(m[f.name], f"metrics.{f.name}")
        metrics = Metrics(**m)
        cost = _mapping(data["cost"], "cost")
        terms = _mapping(cost["terms"], "cost.terms")
        if sorted(terms) != sorted(TERMS):
            raise ValueError(f"cost.terms: must name the terms {', '.join(TERMS)}, got "
                             f"{', '.join(terms) or 'none'}")
        evaluation = Evaluation(
            total=_number(cost["total"], "cost.total"),
            terms={k: _number(terms[k], f"cost.terms.{k}") for k in TERMS},
            metrics=metrics,
        )
        spline = Spline(_numbers(data["knots"], "knots"),
                        _numbers(data["control_points"], "control_points"),
                        _integer(data["degree"], "degree"))
        seed = data.get("seed")
        inputs = data.get("inputs")
        if inputs is not None and not isinstance(inputs, str):
            raise ValueError(f"inputs: must be a string, got {inputs!r}")
        return cls(
            scenario=data["scenario"],
            method=data["method"],
            spline=spline,
            evaluation=evaluation,
            compute_time_s=compute_time,
            evaluations=_integer(data.get("evaluations", 0), "evaluations", least=0),
            seed=None if seed is None else _integer(seed, "seed"),
            history=tuple(np.inf if v is None else _number(v, f"history[{i}]", inf_ok=True)
                          for i, v in enumerate(data.get("history", ()))),
            inputs=inputs,
        )


def _json_number(value: float, name: str, inf_as_null: bool = False) -> float | None:
    """``value`` as a finite float for the file, or ``None`` (``null``) for +inf where
    ``inf_as_null``; ValueError naming ``name`` for any other NaN or infinity."""
    v = float(value)
    if math.isfinite(v):
        return v
    if v == math.inf and inf_as_null:
        return None
    raise ValueError(f"{name}: must be finite to be written, got {v!r}")


def _number(value: object, name: str, inf_ok: bool = False) -> float:
    """``value`` as a float if it is a finite JSON number (not a string, a boolean, NaN or
    an infinity; +inf too where ``inf_ok``)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name}: must be a number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) or (inf_ok and v == math.inf)):
        raise ValueError(f"{name}: must be finite, got {v!r}")
    return v


def _integer(value: object, name: str, least: int | None = None) -> int:
    """``value`` if it is a JSON integer (and >= ``least``, when given)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{name}: must be an integer, got {value!r}")
    if least is not None and value < least:
        raise ValueError(f"{name}: must be >= {least}, got {value!r}")
    return value


def _mapping(value: object, name: str) -> dict:
    """``value`` if it is a JSON object."""
    if not isinstance(value, dict):
        raise ValueError(f"{name}: must be a JSON object, got {str(value)[:60]}")
    return value


def _numbers(value: object, name: str) -> np.ndarray:
    """A (nested) list of JSON numbers as a float array."""
    try:
        arr = np.asarray(value)
    except ValueError:  # a ragged list
        arr = np.asarray(None)
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name}: must be a list of numbers, got {str(value)[:60]}")
    return arr.astype(float)


def write_json_atomic(path: str | os.PathLike, data: object, allow_nan: bool = True) -> None:
    """Write JSON to ``path`` atomically (:func:`uav_spline_env.io.write_text_atomic`);
    ``allow_nan=False`` refuses NaN and infinities (ValueError, nothing written)."""
    write_text_atomic(path, json.dumps(data, indent=1, allow_nan=allow_nan) + "\n")


def write_solution(path: str | os.PathLike, solution: Solution) -> None:
    """Write a solution file atomically.

    Raises
    ------
    ValueError
        A NaN or infinite number where the format has none (nothing is written).
    """
    write_json_atomic(path, solution.to_dict(), allow_nan=False)


class SolutionError(ValueError):
    """A solution file that cannot be read; the message names the file and the field."""


def read_solution(path: str | os.PathLike) -> Solution:
    """Read a solution file written by :func:`write_solution`.

    Raises
    ------
    SolutionError
        Unreadable JSON, or a field missing or of the wrong type.
    """
    try:
        with open(path) as fh:
            data = json.load(fh)
    except (OSError, ValueError) as exc:
        raise SolutionError(f"{path}: cannot read ({exc})") from None
    try:
        return Solution.from_dict(data)
    except KeyError as exc:
        raise SolutionError(f"{path}: {exc.args[0]}: missing") from None
    except (TypeError, ValueError, AttributeError) as exc:
        raise SolutionError(f"{path}: {exc}") from None
