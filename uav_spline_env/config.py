"""Configuration: UAV limits, cost weights, cost and spline settings, mission presets.

All are frozen dataclasses with documented defaults; ``dataclasses.replace`` makes variants.
The defaults describe a small multirotor flying the paper's 2000 x 2000 x 500 m airspace.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from numbers import Integral, Real

__all__ = [
    "PRESETS",
    "CostConfig",
    "CostWeights",
    "SplineConfig",
    "UavLimits",
    "check_integer",
    "check_number",
    "preset",
]


def check_integer(name: str, value: object, low: int, high: int) -> int:
    """``value`` as an int in ``[low, high]``, else ``ValueError`` naming ``name``.

    For settings given as plain arguments (an env's kwargs, often read from YAML): an
    integral float such as ``4096.0`` is taken; ``2.5``, ``True``, ``"2"`` or NaN are not
    (``int()`` would truncate or fail without naming the setting).
    """
    ok = isinstance(value, Integral) and not isinstance(value, bool)
    if not ok and isinstance(value, Real) and not isinstance(value, bool):
        ok = math.isfinite(value) and float(value).is_integer()  # a non-int Real: a float
    if not ok or not low <= int(value) <= high:
        raise ValueError(f"{name} must be an integer in {low}..{high}, got {value!r}")
    return int(value)


def check_number(name: str, value: object, low: float, high: float = math.inf, *,
                 low_open: bool = True) -> float:
    """``value`` as a finite float above ``low`` (or equal, without ``low_open``) and at most
    ``high``, else ``ValueError`` naming ``name``."""
    try:  # a huge int overflows a float: not finite either
        ok = isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value)
    except OverflowError:
        ok = False
    if not ok or not (low < value if low_open else low <= value) or value > high:
        lower = f"{'>' if low_open else '>='} {low:g}"
        bound = lower if high == math.inf else f"{lower} and <= {high:g}"
        raise ValueError(f"{name} must be a finite number {bound}, got {value!r}")
    return float(value)


def _positive(config: object, *names: str, unbounded: bool = False) -> None:
    """Raise ``ValueError`` naming the first of ``names`` that is not a value > 0: finite, or
    also ``inf`` with ``unbounded`` (a limit that never binds)."""
    for name in names:
        value = getattr(config, name)
        if not (0.0 < value < float("inf") or (unbounded and value == float("inf"))):
            kind = "> 0" if unbounded else "finite and > 0"
            raise ValueError(f"{type(config).__name__}.{name} must be {kind}, got {value!r}")


@dataclass(frozen=True)
class UavLimits:
    """Flight envelope of the UAV.

    Parameters
    ----------
    v_cruise_mps : float
        Cruise speed, m/s (default 10). The curve is flown in time ``T = L / v_cruise`` with
        ``t = u T``.
    v_max_mps : float
        Speed limit, m/s (default 15).
    a_max_mps2 : float
        Acceleration limit, m/s^2 (default 5).
    kappa_max_per_m : float
        Curvature limit, 1/m (default 0.05: the inverse of the tightest turn radius, 20 m).
    v_min_mps : float
        Slowest speed the timing ``t = u T`` may ask for, m/s (default 2): a curve whose
        parametric speed nearly stalls hides a near-cusp (a hook of huge curvature on a few
        centimetres) between the cost's samples.
    """

    v_cruise_mps: float = 10.0
    v_max_mps: float = 15.0
    a_max_mps2: float = 5.0
    kappa_max_per_m: float = 0.05
    v_min_mps: float = 2.0

    def __post_init__(self) -> None:
        _positive(self, "v_cruise_mps", "v_min_mps")
        _positive(self, "v_max_mps", "a_max_mps2", "kappa_max_per_m", unbounded=True)


@dataclass(frozen=True)
class CostWeights:
    """Weights ``w`` of the normalised terms of J (paper eq. 4 plus clearance).

    Each term is scaled to be O(1) for a chord-length fit of a paper-like scenario, so the
    weights compare like with like. ``obstacle`` is large: a collision must dominate.

    Parameters
    ----------
    data, curvature, dynamics, length : float
        Default 1 each.
    knots : float
        Default 0.1.
    obstacle : float
        Default 10.
    """

    data: float = 1.0
    curvature: float = 1.0
    dynamics: float = 1.0
    length: float = 1.0
    knots: float = 0.1
    obstacle: float = 10.0

    def __post_init__(self) -> None:
        for f in fields(self):
            if not getattr(self, f.name) >= 0.0:  # NaN fails too
                raise ValueError(f"CostWeights.{f.name} must be >= 0, got "
                                 f"{getattr(self, f.name)!r}")


@dataclass(frozen=True)
class CostConfig:
    """Everything that defines the cost J besides the scenario.

    Parameters
    ----------
    weights : CostWeights
        Default ``CostWeights()``.
    limits : UavLimits
        Default ``UavLimits()``.
    n_samples : int
        Parameter samples (uniform in u, trapezoidal weights) used by J, at least (default
        256). Metrics use a denser grid (see :mod:`uav_spline_env.metrics`).
    samples_per_span : int
        J takes at least this many samples per knot span (default 16), so a spline with
        many control points (an escalated one: up to 162) is not scored between its samples:
        ``max(n_samples, samples_per_span * (n_control - degree))``; 14 control points keep
        256, and 0 keeps ``n_samples`` for any count.
    data_scale_m : float
        Deviation that costs 1 in the data term (RMS distance to the raw waypoints), m
        (default 10).
    curvature_scale_per_m : float
        Curvature ``kappa_ref`` in the curvature term ``int kappa^2 ds / (kappa_ref^2 L_raw)``
        (default 0.003).
    clearance_margin_m : float
        Width of the clearance band beyond the buffer where the obstacle penalty starts, m
        (default 10).
    airspace_scale_m : float
        Depth outside the airspace that costs like one margin inside an obstacle's band, m
        (default 1, small: leaving the airspace is steeply penalised).
    """

    weights: CostWeights = field(default_factory=CostWeights)
    limits: UavLimits = field(default_factory=UavLimits)
    n_samples: int = 256
    samples_per_span: int = 16
    data_scale_m: float = 10.0
    curvature_scale_per_m: float = 0.003
    clearance_margin_m: float = 10.0
    airspace_scale_m: float = 1.0

    def __post_init__(self) -> None:
        for name, least in (("n_samples", 2), ("samples_per_span", 0)):
            value = getattr(self, name)
            if not (isinstance(value, Integral) and value >= least):
                raise ValueError(f"CostConfig.{name} must be an integer >= {least}, got {value!r}")
        _positive(self, "data_scale_m", "curvature_scale_per_m", "clearance_margin_m",
                  "airspace_scale_m")


@dataclass(frozen=True)
class SplineConfig:
    """How splines are built for a problem.

    Parameters
    ----------
    degree : int
        Spline degree (default 3: cubic, as in the paper).
    n_control : int
        Number of control points ``n`` (default 14); there are ``n - degree - 1`` interior
        knots.
    parameterization : str
        Waypoint parameters: ``"chord"`` (default), ``"centripetal"`` or ``"uniform"``.
    min_gap_fraction : float
        Knot repair keeps every knot span >= this fraction of the uniform span, in (0, 1]
        (default 0.1).
    """

    degree: int = 3
    n_control: int = 14
    parameterization: str = "chord"
    min_gap_fraction: float = 0.1

    def __post_init__(self) -> None:
        if not (isinstance(self.degree, Integral) and self.degree >= 1):
            raise ValueError(f"degree must be an integer >= 1, got {self.degree!r}")
        if not (isinstance(self.n_control, Integral) and self.n_control >= self.degree + 1):
            raise ValueError(
                f"n_control must be an integer >= degree + 1 = {self.degree + 1}, "
                f"got {self.n_control!r}"
            )
        # Zero would let repaired knots coincide past the degree (a broken curve).
        if not 0.0 < self.min_gap_fraction <= 1.0:
            raise ValueError(f"min_gap_fraction must be in (0, 1], got {self.min_gap_fraction!r}")


#: Mission presets after the paper's section 2.4.
PRESETS: dict[str, CostConfig] = {
    "default": CostConfig(),
    # Sensor stability: stay on the planned route and turn gently.
    "surveillance": CostConfig(weights=CostWeights(data=3.0, curvature=3.0)),
    # Time-critical: shortest path, smoothness and dynamics still enforced.
    "search_and_rescue": CostConfig(weights=CostWeights(data=0.5, length=5.0)),
}


def preset(name: str, **overrides: object) -> CostConfig:
    """A named :data:`PRESETS` entry, optionally with fields replaced."""
    if name not in PRESETS:
        raise ValueError(f"unknown cost preset {name!r}; choose from {', '.join(sorted(PRESETS))}")
    return replace(PRESETS[name], **overrides)
