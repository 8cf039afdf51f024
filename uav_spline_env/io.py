"""Scenario files: strict JSON read and atomic write (format in ``DESIGN.md``, "File formats").

A scenario file is one JSON object::

    {"name": "paper-like-01",
     "bounds": [[0, 2000], [0, 2000], [0, 500]],
     "start": [0, 0, 20], "goal": [2000, 1800, 200], "buffer": 5.0,
     "obstacles": [{"type": "cylinder", "center": [x, y], "radius": r, "z": [z_min, z_max]},
                   {"type": "box", "min": [x0, y0, z0], "max": [x1, y1, z1]}],
     "waypoints": [[x, y, z], ...]}

All lengths are metres.

* Required: ``bounds`` (3 x 2, ``lo < hi`` per axis), ``start``, ``goal`` (3 numbers each).
* Optional: ``name`` (non-empty string; defaults to the file stem, or to the stem of ``source``
  for :func:`scenario_from_dict`), ``buffer`` (number >= 0, default 5.0), ``obstacles`` (list,
  default ``[]``), ``waypoints`` (a list of >= 2 points of 3 numbers; absent means "let the
  planner make one"; ``null`` is refused), ``description`` (a string, ignored on load and so
  not written back).
* Obstacle keys: ``type`` (``"cylinder"`` or ``"box"``) plus that shape's keys above, and an
  optional ``label`` string (ignored on load).
* Any other key is refused. Numbers must be finite; booleans are not numbers.
* ``start`` and ``goal`` must lie inside the bounds (boundary included) and have an exact signed
  clearance ``>= buffer`` from every obstacle.

Every failure raises :class:`ScenarioError` with one line ``{source}: {field}: {problem}``, e.g.
``scenarios/x.json: obstacles[3].max: box min must be < max on every axis (x: 120.0 >= 100.0)``.
Only the first problem found is reported.
"""

from __future__ import annotations

import functools
import json
import logging
import math
import numbers
import os
import secrets
import stat
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uav_spline_env.world import Box, Cylinder, Obstacle, Scenario

__all__ = [
    "ScenarioError",
    "load_scenario",
    "obstacle_to_dict",
    "save_scenario",
    "scenario_from_dict",
    "scenario_to_dict",
    "write_bytes_atomic",
    "write_text_atomic",
]

logger = logging.getLogger(__name__)

_TOP_KEYS = ("name", "description", "bounds", "start", "goal", "buffer", "obstacles", "waypoints")
_REQUIRED_TOP_KEYS = ("bounds", "start", "goal")
_OBSTACLE_KEYS = {
    "cylinder": ("type", "label", "center", "radius", "z"),
    "box": ("type", "label", "min", "max"),
}
_AXES = "xyz"
DEFAULT_BUFFER = 5.0


class ScenarioError(ValueError):
    """A scenario file or dict is invalid; ``str(err)`` is the whole one-line message."""


def _show(value: Any, limit: int = 60) -> str:
    """Compact one-line rendering of a (JSON-like) value for messages."""
    try:
        text = json.dumps(value, separators=(", ", ": "), default=repr)
    except (TypeError, ValueError):
        text = repr(value)
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _type_name(value: Any) -> str:
    names = {dict: "object", list: "list", tuple: "list", str: "string", bool: "boolean"}
    if value is None:
        return "null"
    return names.get(type(value), type(value).__name__)


#: Largest coordinate, size or buffer a scenario file may give, m (10,000 km).
MAX_MAGNITUDE_M = 1e7


class _Checker:
    """Builds ``{source}: {field}: {problem}`` errors and checks leaf values."""

    def __init__(self, source: str) -> None:
        self.source = source

    def error(self, field: str, problem: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {field}: {problem}")

    def number(self, value: Any, field: str, what: str = "must be a finite number") -> float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise self.error(field, f"{what}, got {_show(value)}")
        try:
            x = float(value)
        except (OverflowError, ValueError):
            x = math.inf
        if not math.isfinite(x):
            raise self.error(field, f"{what}, got {_show(value)}")
        if abs(x) > MAX_MAGNITUDE_M:
            # Metres past any airspace; squared distances of such numbers overflow.
            raise self.error(field, f"must be within +-{MAX_MAGNITUDE_M:g} m, got {_show(value)}")
        return x

    def vector(self, value: Any, field: str, n: int) -> tuple[float, ...]:
        what = f"must be a list of {n} numbers"
        if not isinstance(value, list | tuple) or len(value) != n:
            raise self.error(field, f"{what}, got {_show(value)}")
        if any(isinstance(v, bool) or not isinstance(v, numbers.Real) for v in value):
            raise self.error(field, f"{what}, got {_show(value)}")
        return tuple(self.number(v, field, f"{what} (NaN/inf refused)") for v in value)

    def keys(self, data: dict, allowed: Sequence[str], prefix: str) -> None:
        for key in data:
            if key not in allowed:
                field = f"{prefix}.{key}" if prefix else str(key)
                raise self.error(field, f"unknown field (allowed: {', '.join(allowed)})")


def _parse_bounds(chk: _Checker, value: Any) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise chk.error("bounds", f"must be a list of 3 [lo, hi] pairs, got {_show(value)}")
    out = []
    for i, pair in enumerate(value):
        lo, hi = chk.vector(pair, f"bounds[{i}]", 2)
        if not lo < hi:
            raise chk.error(f"bounds[{i}]", f"{_AXES[i]}: lo must be < hi, got {_show(pair)}")
        out.append((lo, hi))
    return tuple(out)


def _parse_obstacle(chk: _Checker, value: Any, i: int) -> Obstacle:
    prefix = f"obstacles[{i}]"
    if not isinstance(value, dict):
        raise chk.error(prefix, f"must be an object, got {_type_name(value)}")
    if "type" not in value:
        raise chk.error(f"{prefix}.type", "missing required field (cylinder or box)")
    kind = value["type"]
    if not isinstance(kind, str) or kind not in _OBSTACLE_KEYS:
        raise chk.error(f"{prefix}.type", f"unknown obstacle type {_show(kind)} (cylinder or box)")
    allowed = _OBSTACLE_KEYS[kind]
    chk.keys(value, allowed, prefix)
    for key in allowed:
        if key not in ("type", "label") and key not in value:
            raise chk.error(f"{prefix}.{key}", f"missing required field for a {kind}")
    if "label" in value and not isinstance(value["label"], str):
        raise chk.error(f"{prefix}.label", f"must be a string, got {_show(value['label'])}")
    if kind == "cylinder":
        center = chk.vector(value["center"], f"{prefix}.center", 2)
        radius = value["radius"]
        r = chk.number(radius, f"{prefix}.radius", "must be a positive number")
        if not r > 0:
            raise chk.error(f"{prefix}.radius", f"must be a positive number, got {_show(radius)}")
        z0, z1 = chk.vector(value["z"], f"{prefix}.z", 2)
        if not z0 < z1:
            raise chk.error(
                f"{prefix}.z",
                f"cylinder z-range must have z_min < z_max, got {_show(value['z'])}",
            )
        return Cylinder(center=center, radius=r, z=(z0, z1))
    lo = chk.vector(value["min"], f"{prefix}.min", 3)
    hi = chk.vector(value["max"], f"{prefix}.max", 3)
    for axis in range(3):
        if not lo[axis] < hi[axis]:
            raise chk.error(
                f"{prefix}.max",
                f"box min must be < max on every axis "
                f"({_AXES[axis]}: {lo[axis]!r} >= {hi[axis]!r})",
            )
    return Box(min=lo, max=hi)


def _clearance_text(clearance: float, buffer: float) -> str:
    """``clearance`` to 0.1 m, with more digits where rounding would make it look >= buffer."""
    for digits in (1, 3, 6):
        text = f"{clearance:.{digits}f}"
        if float(text) < buffer:
            return text
    return repr(clearance)


def _inside(point: Sequence[float], bounds: Sequence[Sequence[float]]) -> bool:
    """Whether ``point`` lies in the airspace ``bounds`` (faces included)."""
    return all(lo <= v <= hi for v, (lo, hi) in zip(point, bounds, strict=True))


def _check_endpoint(chk: _Checker, field: str, raw: Any, scenario: Scenario) -> None:
    """Refuse a start/goal outside the bounds or closer than ``buffer`` to an obstacle."""
    point = scenario.start if field == "start" else scenario.goal
    if not _inside(point, scenario.bounds):
        raise chk.error(field, f"inside the airspace bounds required, got {_show(raw)}")
    if not scenario.obstacles:
        return
    d = scenario.field.distances(np.asarray(point, dtype=float))  # (n_obstacles,), field order
    j = int(np.argmin(d))
    clearance = float(d[j])
    if clearance < scenario.buffer:
        k = int(scenario.field.order[j])
        shown = _clearance_text(clearance, scenario.buffer)
        raise chk.error(
            field, f"within buffer ({scenario.buffer:g} m) of obstacles[{k}] (clearance {shown} m)"
        )


def scenario_from_dict(data: dict, source: str = "<dict>") -> Scenario:
    """Validate a decoded scenario object and build a :class:`Scenario`.

    Parameters
    ----------
    data : dict
        The decoded JSON object (lists may also be tuples).
    source : str
        Name used at the start of error messages (usually the file path). When ``data`` has no
        ``name``, the scenario is named after ``Path(source).stem``.

    Returns
    -------
    Scenario
        With float tuples everywhere; ``waypoints`` is ``None`` when absent.

    Raises
    ------
    ScenarioError
        On the first problem found, as one line ``{source}: {field}: {problem}``.
    """
    chk = _Checker(source)
    if not isinstance(data, dict):
        raise chk.error("top level", f"must be a JSON object, got {_type_name(data)}")
    chk.keys(data, _TOP_KEYS, "")
    for key in _REQUIRED_TOP_KEYS:
        if key not in data:
            raise chk.error(key, "missing required field")

    name = data.get("name", Path(source).stem)
    if not isinstance(name, str) or not name.strip():
        raise chk.error("name", f"must be a non-empty string, got {_show(name)}")
    try:  # JSON's \udc80 escapes give lone surrogates, which no output file can hold
        name.encode("utf-8")
    except UnicodeEncodeError:
        raise chk.error("name", f"must be valid Unicode text, got {name!r}") from None
    if "description" in data and not isinstance(data["description"], str):
        raise chk.error("description", f"must be a string, got {_show(data['description'])}")

    bounds = _parse_bounds(chk, data["bounds"])
    start = chk.vector(data["start"], "start", 3)
    goal = chk.vector(data["goal"], "goal", 3)

    buffer_raw = data.get("buffer", DEFAULT_BUFFER)
    buffer = chk.number(buffer_raw, "buffer", "must be a number >= 0")
    if buffer < 0:
        raise chk.error("buffer", f"must be a number >= 0, got {_show(buffer_raw)}")

    obstacles_raw = data.get("obstacles", [])
    if not isinstance(obstacles_raw, list | tuple):
        raise chk.error("obstacles", f"must be a list, got {_type_name(obstacles_raw)}")
    obstacles = tuple(_parse_obstacle(chk, o, i) for i, o in enumerate(obstacles_raw))

    waypoints = None
    if "waypoints" in data:
        raw = data["waypoints"]
        if not isinstance(raw, list | tuple) or len(raw) < 2:
            raise chk.error(
                "waypoints", f"must be a list of >= 2 points [x, y, z], got {_show(raw)}"
            )
        waypoints = tuple(chk.vector(p, f"waypoints[{i}]", 3) for i, p in enumerate(raw))
        for i, p in enumerate(waypoints):
            # A raw track may pass obstacles (the smoother then reports it), not leave the
            # airspace: a point outside it is a typo, and the fit would chase it.
            if not _inside(p, bounds):
                raise chk.error(
                    f"waypoints[{i}]", f"inside the airspace bounds required, got {_show(raw[i])}"
                )

    scenario = Scenario(
        name=name,
        bounds=bounds,
        start=start,
        goal=goal,
        buffer=buffer,
        obstacles=obstacles,
        waypoints=waypoints,
    )
    for field in ("start", "goal"):
        _check_endpoint(chk, field, data[field], scenario)
    if scenario.start == scenario.goal:
        # No mission: the straightness ratio L / |goal - start| is undefined.
        raise chk.error("goal", f"must differ from start, got {_show(data['goal'])}")
    return scenario


def obstacle_to_dict(o: Obstacle) -> dict:
    """One obstacle as its JSON mapping (the file format)."""
    if isinstance(o, Cylinder):
        return {
            "type": "cylinder",
            "center": [float(v) for v in o.center],
            "radius": float(o.radius),
            "z": [float(v) for v in o.z],
        }
    if isinstance(o, Box):
        return {"type": "box", "min": [float(v) for v in o.min], "max": [float(v) for v in o.max]}
    raise TypeError(f"not an obstacle: {o!r}")


def scenario_to_dict(s: Scenario) -> dict:
    """Plain JSON-serialisable dict of a scenario (the file format; no validation).

    Parameters
    ----------
    s : Scenario

    Returns
    -------
    dict
        Keys in file order; floats and lists only; ``waypoints`` omitted when ``None``.
    """
    out: dict[str, Any] = {
        "name": str(s.name),
        "bounds": [[float(lo), float(hi)] for lo, hi in s.bounds],
        "start": [float(v) for v in s.start],
        "goal": [float(v) for v in s.goal],
        "buffer": float(s.buffer),
        "obstacles": [obstacle_to_dict(o) for o in s.obstacles],
    }
    if s.waypoints is not None:
        out["waypoints"] = [[float(v) for v in p] for p in s.waypoints]
    return out


class _Duplicated(dict):
    """A JSON object that repeats a key (``duplicate``): found after parsing, so that the
    error can say where it is."""

    duplicate: str


def _no_duplicates(pairs: list[tuple[str, Any]], repeats: list[str]) -> dict:
    """A JSON object as a dict; one that repeats a key is marked, and the key noted in
    ``repeats``."""
    seen: dict[str, Any] = {}
    for key, value in pairs:
        if key in seen:
            marked = _Duplicated(pairs)
            marked.duplicate = key
            repeats.append(key)
            return marked
        seen[key] = value
    return seen


def _duplicate_field(data: Any, where: str = "") -> str | None:
    """The field path of the first repeated key in parsed JSON (``obstacles[0].radius``)."""
    if isinstance(data, _Duplicated):
        return f"{where}.{data.duplicate}" if where else data.duplicate
    items = data.items() if isinstance(data, dict) else enumerate(data) if isinstance(
        data, list) else ()
    for key, value in items:
        inner = f"{where}[{key}]" if isinstance(key, int) else (
            f"{where}.{key}" if where else str(key))
        found = _duplicate_field(value, inner)
        if found is not None:
            return found
    return None


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read and validate a scenario JSON file.

    Parameters
    ----------
    path : str or path-like
        The file; ``str(path)`` starts every error message, and its stem is the default name.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Unreadable file, invalid JSON (including duplicate keys) or any validation failure.
    """
    source = str(path)
    try:
        mode = os.stat(path).st_mode
        if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
            # A FIFO or device would block or stream forever.
            raise ScenarioError(f"{source}: file: cannot read (not a regular file)")
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ScenarioError(f"{source}: file: cannot read ({reason})") from None
    repeats: list[str] = []
    try:
        data = json.loads(text, object_pairs_hook=functools.partial(_no_duplicates,
                                                                    repeats=repeats))
    except json.JSONDecodeError as exc:
        raise ScenarioError(
            f"{source}: json: invalid JSON at line {exc.lineno}, column {exc.colno} ({exc.msg})"
        ) from None
    except (ValueError, RecursionError) as exc:
        raise ScenarioError(f"{source}: json: invalid JSON ({exc})") from None
    if repeats:  # where it is: looked for only then (a walk of 20,000 waypoints costs)
        try:
            repeated = _duplicate_field(data)
        except RecursionError:
            raise ScenarioError(f"{source}: json: invalid JSON (nested too deeply)") from None
        raise ScenarioError(f"{source}: {repeated}: duplicate key (each field once)")
    scenario = scenario_from_dict(data, source=source)
    logger.debug(
        "loaded scenario %s from %s (%d obstacles)", scenario.name, source, len(scenario.obstacles)
    )
    return scenario


def _dumps(d: dict) -> str:
    """Indented JSON with one obstacle / waypoint per line."""
    lines = []
    for key, value in d.items():
        k = json.dumps(key)
        if key in ("obstacles", "waypoints") and value:
            items = ",\n".join(f"    {json.dumps(v, allow_nan=False)}" for v in value)
            lines.append(f"  {k}: [\n{items}\n  ]")
        else:
            lines.append(f"  {k}: {json.dumps(value, allow_nan=False)}")
    return "{\n" + ",\n".join(lines) + "\n}\n"


@functools.cache
def _umask() -> int:
    """The process's umask, read once: setting it to read it back changes it for a moment in
    every thread, so files another thread creates then would get no umask."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8, as is: no newline translation) with :func:`write_bytes_atomic`."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` so that ``path`` never holds a partial file.

    The bytes go to a temporary file in the same folder (created if missing), are flushed to
    disk, get the permissions a plain ``open`` would give (``0o666`` less the umask), and are
    renamed over ``path``. Every output file of the project (scenarios, solutions, tables,
    configs, figures, plan caches) is written this way.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # At most 200 bytes of the name: the 18 added must not take a legal name past NAME_MAX.
    stem = os.fsencode(path.name)[:200].decode(errors="ignore")
    tmp: Path | None = None
    try:
        for _ in range(100):
            # The name before the file: a Ctrl-C that lands just after the file is created
            # (inside ``tempfile.mkstemp`` it left it behind) still finds it to remove.
            tmp = path.parent / f".{stem}.{secrets.token_hex(6)}.tmp"
            try:
                fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
                break
            except FileExistsError:  # another writer's (48 random bits): draw again
                tmp = None
        else:
            raise FileExistsError(f"{path}: no free temporary name beside it")
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
            os.fchmod(fh.fileno(), 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        raise


def save_scenario(s: Scenario, path: str | os.PathLike) -> None:
    """Write a scenario as JSON, atomically (temp file in the same folder, then ``os.replace``).

    The scenario is validated first (as :func:`load_scenario` would), so a file that could not
    be loaded back is never written. The parent folder is created if missing.

    Parameters
    ----------
    s : Scenario
    path : str or path-like

    Raises
    ------
    ScenarioError
        When ``s`` is not a valid scenario (message names ``path``).
    """
    path = Path(path)
    data = scenario_to_dict(s)
    scenario_from_dict(data, source=str(path))
    text = _dumps(data)
    write_text_atomic(path, text)
    logger.debug("saved scenario %s to %s", s.name, path)
