"""Where episodes come from: scenario banks, per-scenario prepared data and its cache.

Shared by :mod:`~uav_spline_env.envs.uav_spline`, :mod:`~uav_spline_env.envs.uav_spline_place`
and :mod:`~uav_spline_env.envs.vector`.

* :class:`ScenarioSource` — the scenarios an env draws from on ``reset``: by default the
  first ``bank_size`` :func:`~uav_spline_env.scenarios.paper_like` seeds of a split
  (``"train"``: :data:`~uav_spline_env.scenarios.TRAIN_SEEDS` 1000-8999, ``"test"``:
  :data:`~uav_spline_env.scenarios.TEST_SEEDS` 9000-9999), so policies are evaluated on seeds
  they never trained on; or an explicit list / a named suite.
* :class:`PreparedScenario` — everything an episode needs that does not depend on the actions:
  the :class:`~uav_spline_env.problem.Problem`, the chord-length fit and its cost ``J0``, and the
  observation features of the raw path and of the chord spline. Built lazily (the first build
  of a scenario plans its raw path, 0.1-2 s; the planner caches plans on disk) and cached per
  process (:func:`prepare`), so a reset from a warm bank is a dictionary look-up.
* :class:`SplineFeaturizer` — the per-bin features of a spline for the observation.

Observation features are resampled along the spline parameter ``u`` into ``n_bins`` equal
bins, so their size does not depend on the waypoint or obstacle count.
"""

from __future__ import annotations

import logging
import os
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple, Union

import numpy as np
from numba import njit

from uav_spline_env.config import CostConfig, SplineConfig, check_integer, preset
from uav_spline_env.cost import TERMS, CostResult
from uav_spline_env.io import load_scenario, scenario_from_dict
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import SPLITS, bank_scenario, scenario_sources
from uav_spline_env.world import Scenario

__all__ = [
    "GAP_FEATURES",
    "N_BINS",
    "PATH_FEATURES",
    "ChordFit",
    "SPLINE_FEATURES",
    "PreparedScenario",
    "ScenarioLike",
    "ScenarioSource",
    "SplineFeaturizer",
    "as_scenario",
    "cost_config_from",
    "fit_chord",
    "gap_features",
    "path_features",
    "prepare",
    "prepare_problem",
]

logger = logging.getLogger(__name__)

#: Something that names one scenario: the object, a scenario-file dict, or a file path.
ScenarioLike = Union[Scenario, Mapping, str, os.PathLike]  # noqa: UP007 - runtime alias

#: Default number of parameter bins of the per-bin observation features.
N_BINS = 16
#: Most bins (the observation grows with them).
MAX_BINS = 1000

#: Per-bin features of the raw path, in column order.
PATH_FEATURES = ("turn", "density", "clearance")
#: Per-bin features of the current spline, in column order.
SPLINE_FEATURES = ("curvature", "clearance", "deviation")
#: Per-knot-gap features of the raw path and a spline, in column order (:func:`gap_features`).
GAP_FEATURES = ("turn", "raw_clearance", "curvature", "clearance", "deviation")

#: Samples of the raw polyline per bin for its clearance feature.
RAW_SAMPLES_PER_BIN = 8
#: Clearance (beyond the buffer) that maps to tanh(1) in the raw-path clearance feature, m.
RAW_CLEARANCE_SCALE_M = 50.0

#: Most prepared scenarios kept in the process-wide cache (~70 kB each). Large enough for
#: the shipped training bank, so envs stepped in one process (``DummyVecEnv``) share every
#: entry instead of each preparing and holding its own.
CACHE_SIZE = 8192


def as_scenario(item: ScenarioLike) -> Scenario:
    """A :class:`Scenario` from the object itself, a scenario-file dict or a file path.

    Raises
    ------
    ScenarioError
        An invalid dict or file (one-line message naming the source and the field).
    TypeError
        Anything else.
    """
    if isinstance(item, Scenario):
        return item
    if isinstance(item, Mapping):
        return scenario_from_dict(dict(item))
    if isinstance(item, str | os.PathLike):
        return load_scenario(Path(item))
    raise TypeError(
        f"scenario must be a Scenario, a scenario dict or a file path, got {type(item).__name__}"
    )


def cost_config_from(cost: str | CostConfig) -> CostConfig:
    """A :class:`CostConfig` from a preset name (:data:`~uav_spline_env.config.PRESETS`)."""
    if isinstance(cost, CostConfig):
        return cost
    if isinstance(cost, str):
        return preset(cost)
    raise TypeError(f"cost must be a preset name or a CostConfig, got {type(cost).__name__}")


def _bin_index(u: np.ndarray, n_bins: int) -> np.ndarray:
    return np.minimum((np.asarray(u) * n_bins).astype(np.intp), n_bins - 1)


def _bin_table(u: np.ndarray, n_bins: int) -> np.ndarray:
    """Padded ``(n_bins, K)`` indices into ``u`` per bin; padding points at index ``len(u)``."""
    b = _bin_index(u, n_bins)
    counts = np.bincount(b, minlength=n_bins)
    table = np.full((n_bins, max(int(counts.max()), 1)), len(u), dtype=np.intp)
    _fill_bins(b, table)
    return table


@njit(cache=True, error_model="numpy")
def _fill_bins(b, table):
    """Each bin's indices in increasing order (a stable sort by bin)."""
    fill = np.zeros(len(table), dtype=np.intp)
    for i in range(len(b)):
        table[b[i], fill[b[i]]] = i
        fill[b[i]] += 1


def _turning_angles(points: np.ndarray) -> np.ndarray:
    """Turning angle at each vertex of a polyline, rad, shape ``(W,)`` (0 at the ends)."""
    a = np.zeros(len(points))
    if len(points) < 3:
        return a
    cos = np.empty(len(points) - 2)
    ok = np.empty(len(points) - 2, dtype=np.bool_)
    _turn_cosines(np.ascontiguousarray(points, dtype=float), cos, ok)
    a[1:-1] = np.where(ok, np.arccos(cos), 0.0)
    return a


@njit(cache=True, error_model="numpy")
def _turn_cosines(points, cos, ok):
    """Cosine of the turn at each inner vertex (clipped to [-1, 1]) and whether both of its
    segments are longer than 1e-12 m; a zero-length segment's direction counts as 0."""
    W = len(points)
    e = np.zeros((W - 1, 3))
    long = np.empty(W - 1, dtype=np.bool_)
    for i in range(W - 1):
        dx = points[i + 1, 0] - points[i, 0]
        dy = points[i + 1, 1] - points[i, 1]
        dz = points[i + 1, 2] - points[i, 2]
        n = np.sqrt(dx * dx + dy * dy + dz * dz)
        long[i] = n > 1e-12
        if long[i]:
            e[i, 0], e[i, 1], e[i, 2] = dx / n, dy / n, dz / n
    for i in range(W - 2):
        c = e[i, 0] * e[i + 1, 0] + e[i, 1] * e[i + 1, 1] + e[i, 2] * e[i + 1, 2]
        cos[i] = _min(_max(c, -1.0), 1.0)  # np.clip: NaN stays NaN
        ok[i] = long[i] and long[i + 1]


def path_features(
    problem: Problem, n_bins: int = N_BINS, turn: np.ndarray | None = None
) -> np.ndarray:
    """Per-bin features of the raw path, all in [-1, 1], shape ``(n_bins, 3)``.

    ``turn`` is the waypoints' turning angles, rad, shape ``(W,)``, when already at hand.

    Columns (:data:`PATH_FEATURES`):

    * ``turn`` — largest turning angle of a waypoint in the bin / pi, in [0, 1].
    * ``density`` — ``tanh(count / mean_count - 1)`` of the waypoints in the bin: where the
      raw track is dense in ``u`` (short segments), chord-length knots cluster.
    * ``clearance`` — ``tanh((d - buffer) / 50 m)`` with ``d`` the least exact clearance of
      the raw polyline sampled in the bin.
    """
    u, wp = problem.params, problem.waypoints
    angles = _turning_angles(wp) if turn is None else turn
    su = (np.arange(n_bins * RAW_SAMPLES_PER_BIN) + 0.5) / (n_bins * RAW_SAMPLES_PER_BIN)
    turn = np.zeros(n_bins)
    counts = np.zeros(n_bins)
    pts = np.empty((len(su), 3))
    _raw_path_bins(u, wp, angles / np.pi, su, turn, counts, pts)
    density = np.tanh(counts / (len(u) / n_bins) - 1.0)
    d = problem.scenario.signed_distance(pts)
    d = np.minimum(d, problem.scenario.buffer + 10.0 * RAW_CLEARANCE_SCALE_M)  # inf-safe
    dmin = d.reshape(n_bins, RAW_SAMPLES_PER_BIN).min(axis=1)
    clearance = np.tanh((dmin - problem.scenario.buffer) / RAW_CLEARANCE_SCALE_M)
    return np.stack([turn, density, clearance], axis=-1)


# Compiled: the bins and the interpolation are a dozen small numpy calls (ufunc.at, three
# np.interp) that cost far more than their arithmetic, once per observation.


@njit(cache=True)
def _max(a, b):
    """``np.maximum(a, b)``: NaN wins, as numpy's does."""
    return a if (a >= b or a != a) else b


@njit(cache=True)
def _min(a, b):
    """``np.minimum(a, b)``: NaN wins, as numpy's does."""
    return a if (a <= b or a != a) else b


@njit(cache=True, error_model="numpy")
def _raw_path_bins(u, wp, turn_value, su, turn, counts, pts):
    """Per-bin largest ``turn_value`` and waypoint count (``_bin_index`` bins of ``u``), and
    the polyline at ``su`` exactly as ``np.interp`` over the points where ``u`` increases."""
    n_bins = len(turn)
    for i in range(len(u)):
        k = min(int(u[i] * n_bins), n_bins - 1)
        counts[k] += 1.0
        turn[k] = _max(turn[k], turn_value[i])
    keep = np.empty(len(u), dtype=np.intp)
    n = 0
    for i in range(len(u)):
        if i == 0 or u[i] > u[i - 1]:
            keep[n] = i
            n += 1
    j = 0
    for s in range(len(su)):
        x = su[s]
        for e in range(3):
            lo, hi = keep[0], keep[n - 1]
            if x >= u[hi]:
                pts[s, e] = wp[hi, e]
                continue
            if x < u[lo]:
                pts[s, e] = wp[lo, e]
                continue
            while j < n - 2 and u[keep[j + 1]] <= x:
                j += 1
            a, b = keep[j], keep[j + 1]
            slope = (wp[b, e] - wp[a, e]) / (u[b] - u[a])
            y = slope * (x - u[a]) + wp[a, e]
            if np.isnan(y):  # np.interp's fallbacks
                y = slope * (x - u[b]) + wp[b, e]
                if np.isnan(y) and wp[a, e] == wp[b, e]:
                    y = wp[a, e]
            pts[s, e] = y


def gap_features(
    problem: Problem, knots: np.ndarray, result: CostResult, turn: np.ndarray | None = None
) -> np.ndarray:
    """Features of each knot gap of a spline, all in [-1, 1], shape ``(q + 1, 5)``.

    The gaps are ``[0, t_1), [t_1, t_2), ..., [t_q, 1]`` of the interior ``knots``: exactly
    the spans a knot-placement action rescales, so each row describes what one action entry
    acts on. Columns (:data:`GAP_FEATURES`):

    * ``turn`` — largest turning angle of a raw waypoint in the gap / pi.
    * ``raw_clearance`` — ``min(tanh((d - buffer) / 50 m), tanh(1))``, ``d`` the least exact
      clearance of a raw waypoint in the gap: capped at the neutral value, so every
      clearance beyond 50 m reads alike (the shipped policies were trained so).
    * ``curvature``, ``clearance``, ``deviation`` — as :class:`SplineFeaturizer`, over the
      cost's samples (and waypoints) of the spline in the gap.

    A gap with no waypoint or sample gets the neutral value (0, or tanh(1) for clearance).

    Parameters
    ----------
    problem : Problem
    knots : ndarray, shape (q,)
        Interior knots of the spline that ``result`` scored.
    result : CostResult
        ``problem.cost(..., samples=True)`` of that one spline.
    turn : ndarray, shape (W,), optional
        The waypoints' turning angles, rad, when already at hand.
    """
    cfg = problem.cost_config
    b, m = problem.scenario.buffer, cfg.clearance_margin_m
    smp = result.samples
    if smp is None:
        raise ValueError("gap_features needs problem.cost(..., samples=True)")
    q = len(knots)
    out = np.zeros((q + 1, len(GAP_FEATURES)))
    out[:, [1, 3]] = np.tanh(1.0)
    angles = _turning_angles(problem.waypoints) if turn is None else turn
    raw = problem.scenario.signed_distance(problem.waypoints)
    _gap_bins(
        knots,
        problem.params,
        problem.sample_params,
        angles / np.pi,
        np.tanh((np.minimum(raw, b + 1e3) - b) / RAW_CLEARANCE_SCALE_M),
        np.tanh(np.sqrt(smp["kappa"][0] / cfg.limits.kappa_max_per_m)),
        np.tanh((np.minimum(smp["clearance"][0], b + m) - b) / m),
        np.tanh(smp["residual"][0] / (3.0 * cfg.data_scale_m)),
        out,
    )
    return out


@njit(cache=True, error_model="numpy")
def _gap_bins(knots, params, sample_params, turn, raw, kappa, clear, residual, out):
    """Largest (turn, kappa, residual) and least (raw, clear) value per knot gap, into
    ``out``'s columns: waypoint values by ``params``, sample values by ``sample_params``."""
    gw = np.searchsorted(knots, params, side="right")
    gs = np.searchsorted(knots, sample_params, side="right")
    for i in range(len(params)):
        g = gw[i]
        out[g, 0] = _max(out[g, 0], turn[i])
        out[g, 1] = _min(out[g, 1], raw[i])
        out[g, 4] = _max(out[g, 4], residual[i])
    for i in range(len(sample_params)):
        g = gs[i]
        out[g, 2] = _max(out[g, 2], kappa[i])
        out[g, 3] = _min(out[g, 3], clear[i])


class SplineFeaturizer:
    """Per-bin features of splines on one problem, for the observation.

    Parameters
    ----------
    problem : Problem
    n_bins : int

    Notes
    -----
    Columns (:data:`SPLINE_FEATURES`), each in [-1, 1]:

    * ``curvature`` — ``tanh(sqrt(max kappa / kappa_max))`` over the cost's samples in the
      bin (``kappa_max`` from the problem's :class:`~uav_spline_env.config.UavLimits`; the
      square root spreads the typical ``kappa << kappa_max``; 0.76 at the limit).
    * ``clearance`` — ``tanh((min(d, b + m) - b) / m)`` with ``d`` the banded exact clearance
      (:class:`~uav_spline_env.world.ClearanceBand`, exact up to ``b + m``), ``b`` the buffer
      and ``m`` the cost's clearance margin: -1 deep inside an obstacle, 0 on the buffer,
      tanh(1) beyond the band.
    * ``deviation`` — ``tanh(max |C(u_i) - p_i| / (3 data_scale_m))`` over the waypoints
      ``p_i`` whose parameter ``u_i`` is in the bin (0 for a bin without waypoints).

    These are observation features only; J and its terms come from ``problem.cost``.
    """

    def __init__(self, problem: Problem, n_bins: int = N_BINS) -> None:
        self.problem = problem
        self.n_bins = int(n_bins)
        # The cost's samples are sorted in u, so each bin is a contiguous run of them.
        bins = _bin_index(problem.sample_params, self.n_bins)
        self.starts = np.searchsorted(bins, np.arange(self.n_bins))
        self.table = _bin_table(problem.params, self.n_bins)
        cfg = problem.cost_config
        self.inv_kappa = 1.0 / cfg.limits.kappa_max_per_m
        self.buffer = problem.scenario.buffer
        self.margin = cfg.clearance_margin_m
        self.inv_data = 1.0 / (3.0 * cfg.data_scale_m)

    def __call__(self, result: CostResult) -> np.ndarray:
        """Features from what the cost saw (``problem.cost(..., samples=True)``).

        Parameters
        ----------
        result : CostResult
            With ``samples`` for ``P`` splines.

        Returns
        -------
        ndarray, shape (P, n_bins, 3)
        """
        smp = result.samples
        if smp is None:
            raise ValueError("SplineFeaturizer needs problem.cost(..., samples=True)")
        kappa = smp["kappa"]
        out = np.empty(kappa.shape[:-1] + (len(SPLINE_FEATURES), self.n_bins))
        kmax = np.maximum.reduceat(kappa, self.starts, axis=-1)
        np.tanh(np.sqrt(kmax * self.inv_kappa), out=out[..., 0, :])
        d = np.minimum(smp["clearance"], self.buffer + self.margin)
        dmin = np.minimum.reduceat(d, self.starts, axis=-1)
        np.tanh((dmin - self.buffer) * (1.0 / self.margin), out=out[..., 1, :])
        dev = smp["residual"]
        padded = np.zeros(dev.shape[:-1] + (dev.shape[-1] + 1,))  # a 0 for the table's padding
        padded[..., :-1] = dev
        np.tanh(padded[..., self.table].max(axis=-1) * self.inv_data, out=out[..., 2, :])
        return np.swapaxes(out, -1, -2)


@dataclass(frozen=True, eq=False)
class PreparedScenario:
    """A scenario made ready for episodes (built by :func:`prepare`, read-only arrays).

    Attributes
    ----------
    problem : Problem
    chord_knots : ndarray, shape (q,)
        Chord-length interior knots (the starting state and the ``UavSplinePlace`` baseline).
    chord_full_knots : ndarray, shape (q + 2 degree + 2,)
    chord_control_points : ndarray, shape (n, 3)
        The pinned least-squares fit on the chord knots, m.
    j0 : float
        J of the chord fit: the reward normaliser.
    terms0 : dict of str to float
        Its unweighted terms.
    path_features : ndarray, shape (n_bins, 3)
        :func:`path_features`.
    chord_features : ndarray, shape (n_bins, 3)
        :class:`SplineFeaturizer` of the chord fit.
    chord_gap_features : ndarray, shape (q + 1, 5)
        :func:`gap_features` of the chord fit.
    featurizer : SplineFeaturizer
    """

    problem: Problem
    chord_knots: np.ndarray
    chord_full_knots: np.ndarray
    chord_control_points: np.ndarray
    j0: float
    terms0: dict[str, float]
    path_features: np.ndarray
    chord_features: np.ndarray
    chord_gap_features: np.ndarray
    featurizer: SplineFeaturizer

    @property
    def name(self) -> str:
        return self.problem.scenario.name


def _build(
    scenario: Scenario, spline: SplineConfig, cost: CostConfig, n_bins: int
) -> PreparedScenario:
    return prepare_problem(Problem.from_scenario(scenario, spline=spline, cost_config=cost), n_bins)


def prepare_problem(
    problem: Problem, n_bins: int = N_BINS, chord_fit: ChordFit | None = None
) -> PreparedScenario:
    """The :class:`PreparedScenario` of an existing problem (not cached).

    What a solver that uses an env's observation needs (e.g. a learned knot policy).
    ``chord_fit`` is the problem's :func:`fit_chord` when already at hand; its arrays are
    kept in the result, and made read-only.
    """
    scenario = problem.scenario
    knots, full, c, res = chord_fit if chord_fit is not None else fit_chord(problem)
    j0 = float(res.total[0])
    if not (np.isfinite(j0) and j0 > 0):
        raise RuntimeError(f"{scenario.name}: chord fit has invalid cost J0={j0!r}")
    featurizer = SplineFeaturizer(problem, n_bins)
    turn = _turning_angles(problem.waypoints)
    arrays = [
        knots,
        full,
        c,
        path_features(problem, n_bins, turn),
        featurizer(res)[0],
        gap_features(problem, knots, res, turn),
    ]
    for a in arrays:
        a.setflags(write=False)
    return PreparedScenario(
        problem=problem,
        chord_knots=arrays[0],
        chord_full_knots=arrays[1],
        chord_control_points=arrays[2],
        j0=j0,
        terms0={t: float(res.terms[t][0]) for t in TERMS},
        path_features=arrays[3],
        chord_features=arrays[4],
        chord_gap_features=arrays[5],
        featurizer=featurizer,
    )


class ChordFit(NamedTuple):
    """A problem's chord-length fit (:func:`fit_chord`).

    Attributes
    ----------
    knots : ndarray, shape (q,)
        The chord-length interior knots.
    full_knots : ndarray, shape (q + 2 degree + 2,)
        The same, clamped.
    control_points : ndarray, shape (n, 3)
        Their pinned least-squares control points, m.
    cost : CostResult
        ``problem.cost(..., samples=True)`` of that spline.
    """

    knots: np.ndarray
    full_knots: np.ndarray
    control_points: np.ndarray
    cost: CostResult


def fit_chord(problem: Problem) -> ChordFit:
    """The chord-length knots, their pinned least-squares fit and its cost with samples."""
    knots = problem.chord_knots()
    full = problem.full_knots(knots)
    c = problem.fit(knots, full)
    return ChordFit(knots, full, c, problem.cost(full, c, samples=True))


_CACHE: OrderedDict[tuple, PreparedScenario] = OrderedDict()


def prepare(
    scenario: Scenario,
    spline: SplineConfig | None = None,
    cost: CostConfig | None = None,
    n_bins: int = N_BINS,
) -> PreparedScenario:
    """The :class:`PreparedScenario` of a scenario, from the process-wide LRU cache.

    The cache is keyed by scenario *content* (``Scenario`` is a frozen dataclass) and the
    settings, so envs in one process share the work; it holds :data:`CACHE_SIZE` entries.
    """
    spline = spline or SplineConfig()
    cost = cost or CostConfig()
    try:
        key: tuple | None = (scenario, spline, cost, int(n_bins))
        hash(key)
    except TypeError:  # a scenario built by hand with lists: usable, just not cached
        key = None
    if key is not None and key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    entry = _build(scenario, spline, cost, n_bins)
    logger.debug("prepared %s: J0=%.4g", scenario.name, entry.j0)
    if key is not None:
        _CACHE[key] = entry
        while len(_CACHE) > CACHE_SIZE:
            _CACHE.popitem(last=False)
    return entry


class ScenarioSource:
    """The scenarios an environment draws from, prepared lazily and kept per index.

    Parameters
    ----------
    split : {"train", "test", "train-mixed"}
        The default bank: the first ``bank_size`` scenarios of the split
        (:func:`~uav_spline_env.scenarios.bank`): ``paper_like(seed)`` over
        :data:`~uav_spline_env.scenarios.TRAIN_SEEDS` (1000-8999) or
        :data:`~uav_spline_env.scenarios.TEST_SEEDS` (9000-9999), or those training seeds
        alternating with :func:`~uav_spline_env.scenarios.mixed_layout` ones.
    bank_size : int
        Number of bank scenarios, 1 to the size of the split.
    scenarios : str or sequence of ScenarioLike, optional
        Replaces the bank: a folder of scenario files (``*.json``, sorted by name), one file or
        a suite name (:data:`uav_spline_env.scenarios.SUITES`), resolved as ``uav-spline
        compare --scenarios`` resolves them (:func:`~uav_spline_env.scenarios.scenario_sources`);
        or a scenario, a scenario dict, or a list of scenarios / dicts / file paths.
    spline : SplineConfig
    cost : CostConfig
    n_bins : int
        Path bins of the observation (>= 1).
    """

    def __init__(
        self,
        split: str = "train",
        bank_size: int = 32,
        scenarios: str | ScenarioLike | Sequence[ScenarioLike] | None = None,
        *,
        spline: SplineConfig | None = None,
        cost: CostConfig | None = None,
        n_bins: int = N_BINS,
    ) -> None:
        self.spline = spline or SplineConfig()
        self.cost = cost or CostConfig()
        self.n_bins = check_integer("n_bins", n_bins, 1, MAX_BINS)
        self._items: list[ScenarioLike | int]
        if scenarios is None:
            if split not in SPLITS:
                raise ValueError(f"split must be one of {', '.join(sorted(SPLITS))}, got "
                                 f"{split!r}")
            seeds = SPLITS[split]
            self._items = list(seeds[: check_integer("bank_size", bank_size, 1, len(seeds))])
        elif isinstance(scenarios, str | os.PathLike):
            # A folder, a file or a suite name: the rule of ``uav-spline compare --scenarios``.
            self._items = [s for s, _ in scenario_sources(scenarios)]
        else:
            if isinstance(scenarios, Scenario | Mapping):
                scenarios = [scenarios]
            self._items = [as_scenario(s) for s in scenarios]  # validate files up front
            if not self._items:
                raise ValueError("scenarios must not be empty")
        self._prepared: list[PreparedScenario | None] = [None] * len(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __getitem__(self, index: int) -> PreparedScenario:
        """The prepared scenario at ``index`` (planned and cached on first use)."""
        entry = self._prepared[index]
        if entry is None:
            item = self._items[index]
            scenario = (bank_scenario(item) if isinstance(item, int | tuple)
                        else as_scenario(item))
            entry = prepare(scenario, self.spline, self.cost, self.n_bins)
            self._prepared[index] = entry
        return entry

    def sample(self, rng: np.random.Generator) -> PreparedScenario:
        """One prepared scenario drawn uniformly with ``rng``."""
        return self[int(rng.integers(len(self._items)))]

    def prepare(self, scenario: ScenarioLike) -> PreparedScenario:
        """A scenario outside the bank, with this source's settings."""
        return prepare(as_scenario(scenario), self.spline, self.cost, self.n_bins)

    def __getstate__(self) -> dict:
        # Pickles carry the recipe, not the prepared problems: a worker rebuilds (from the
        # planner's disk cache) what it uses.
        state = dict(self.__dict__)
        state["_prepared"] = [None] * len(self._items)
        return state
