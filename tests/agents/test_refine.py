"""Control-point refinement: never worse, ends pinned, honest about collisions."""

import dataclasses

import numpy as np
import pytest
from scipy.interpolate import BSpline

from agents.refine import (
    ESCALATION_GROWTH,
    ESCALATION_STEPS,
    ChordRefineSolver,
    RefineConfig,
    dense_track,
    escalate,
    escalation,
    planner_track,
    refine,
    violating_samples,
)
from uav_spline_env.evaluation import evaluate
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import paper_like, wall_gap
from uav_spline_env.world import Box, Cylinder, Scenario


@pytest.fixture(scope="module")
def problem() -> Problem:
    return Problem.from_scenario(wall_gap())


@pytest.fixture(scope="module")
def paper_problem() -> Problem:
    return Problem.from_scenario(paper_like(1))


def _check_result(pb: Problem, spline, res):
    np.testing.assert_array_equal(res.spline.knots, spline.knots)
    np.testing.assert_array_equal(res.spline.control_points[[0, -1]],
                                  spline.control_points[[0, -1]])
    np.testing.assert_array_equal(res.spline.control_points[0], pb.scenario.start)
    np.testing.assert_array_equal(res.spline.control_points[-1], pb.scenario.goal)
    lo, hi = pb.scenario.bounds_array.T
    assert np.all((res.spline.control_points >= lo) & (res.spline.control_points <= hi))
    ev = evaluate(pb, res.spline)
    assert res.cost == pytest.approx(ev.total, rel=1e-12)
    assert res.safe == (ev.collision_free and ev.metrics.inside_bounds)
    assert res.initial_cost == pytest.approx(evaluate(pb, spline).total, rel=1e-12)


@pytest.mark.parametrize("name", ["problem", "paper_problem"])
def test_refinement_fixes_the_chord_fit_and_keeps_ends_and_knots(request, name):
    pb = request.getfixturevalue(name)
    spline = pb.spline_from_knots(pb.chord_knots())
    assert not evaluate(pb, spline).collision_free  # the plain fit cuts a corner
    res = refine(pb, spline)
    _check_result(pb, spline, res)
    assert res.safe and res.cost < 0.1 * res.initial_cost


def test_refinement_never_worsens_j(problem):
    # From an already refined curve, and with a tiny iteration budget.
    first = refine(problem, problem.spline_from_knots(problem.chord_knots()))
    again = refine(problem, first.spline, RefineConfig(max_iter=5, local_iter=2))
    _check_result(problem, first.spline, again)
    assert again.cost <= first.cost
    rng = np.random.default_rng(0)
    for _ in range(3):
        interior = problem.repair(problem.chord_knots() + rng.normal(0, 0.02, problem.n_interior))
        s = problem.spline_from_knots(interior)
        res = refine(problem, s, RefineConfig(max_iter=20, local_iter=5, max_retries=0))
        assert res.cost <= res.initial_cost


def test_failure_is_reported_and_weight_retries_are_bounded():
    # A raw track straight through the wall (not its gap): the refinement cannot pull the curve
    # out, the weight retries run out, and the result says so; J is still no worse.
    sc = wall_gap()
    a, b, c = np.array([0, 0, 20.0]), np.array([990, 300, 100.0]), np.array([2000, 1800, 200.0])
    t = np.linspace(0, 1, 20)[:, None]
    pb = Problem(sc, np.vstack([a + (b - a) * t[:-1], b + (c - b) * t]))
    spline = pb.spline_from_knots(pb.chord_knots())
    res = refine(pb, spline, RefineConfig(max_iter=3, local_iter=0, max_retries=2))
    assert not res.safe and res.retries == 2
    assert res.obstacle_weight in (10.0, 10.0 * 4, 10.0 * 16)
    assert res.cost < res.initial_cost
    assert len(res.history) == 1 + 3 and res.cost == min(res.history)
    _check_result(pb, spline, res)


def test_violating_samples_flag_the_collision(problem):
    spline = problem.spline_from_knots(problem.chord_knots())
    bad = violating_samples(problem, spline.knots, spline.control_points)
    assert bad.shape == problem.sample_params.shape and bad.any() and not bad.all()
    clearance = problem.scenario.signed_distance(spline(problem.sample_params))
    reach = problem.scenario.buffer + problem.cost_config.clearance_margin_m
    assert bad[clearance < reach].all()


def test_violating_samples_flag_a_stall_below_v_min():
    # A straight flight through open air whose control points bunch up mid-way: no curvature,
    # no obstacle, in bounds; only the speed drops below v_min there (scipy's derivative).
    sc = dataclasses.replace(wall_gap(), obstacles=())
    pb = Problem.from_scenario(sc)
    n = pb.n_control
    f = np.r_[np.linspace(0.0, 0.45, n // 2), np.linspace(0.55, 1.0, n - n // 2)]
    f[n // 2 - 1 : n // 2 + 2] = 0.5
    c = sc.start + f[:, None] * (np.asarray(sc.goal) - sc.start)
    knots = pb.full_knots(pb.chord_knots())
    speed = np.linalg.norm(BSpline(knots, c, 3).derivative()(pb.sample_params), axis=1)
    lim = pb.cost_config.limits
    v = speed * lim.v_cruise_mps / (pb.sample_weights * speed).sum()
    slow = v < lim.v_min_mps
    assert slow.any()
    bad = violating_samples(pb, knots, c)
    assert bad[slow].all()
    assert not bad[(v > lim.v_min_mps * 1.01) & (v < lim.v_max_mps * 0.99)].any()


def test_escalation_grows_the_control_points(problem):
    probs = list(escalation(problem, 1.5, 2))
    assert [p.n_control for p in probs] == [14, 21, 32][: len(probs)]
    assert probs[0] is problem and all(p.cost_config == problem.cost_config for p in probs)
    assert list(escalation(problem, 1.5, 0)) == [problem]


def test_history_ends_at_the_returned_curve_when_safer_beats_lower():
    # A 10 m airspace: every refined pass has a lower J than the chord fit but is not safe,
    # so the safe chord fit is returned; its J, not the rejected passes', ends the history.
    sc = Scenario("tiny", ((0, 10), (0, 10), (0, 5)), (1, 1, 2.5), (9, 9, 2.5), 0.5,
                  (Cylinder((5.0, 5.0), 1.0, (0.0, 5.0)),))
    sol = ChordRefineSolver().solve(Problem.from_scenario(sc), seed=0)
    assert sol.evaluation.collision_free
    assert sol.history[-1] == pytest.approx(sol.evaluation.total, rel=1e-12)


def test_chord_refine_solver(problem):
    sol = ChordRefineSolver().solve(problem, seed=0)
    assert sol.method == "chord+refine" and sol.evaluation.collision_free
    assert sol.evaluations > 1 and sol.compute_time_s > 0
    assert sol.history[-1] == pytest.approx(sol.evaluation.total, rel=1e-12)


def test_default_escalation_finds_a_safe_curve_through_a_tight_slalom():
    # Four 40 m walls, each with a 26 m gap at alternate ends: 14 and 21 control points
    # cannot thread them with chord-length knots; 32 (the second step) can. (With J's 256
    # samples fixed, 8 a span at 32, it took 48.)
    walls = []
    for x, (lo, hi) in zip((400.0, 800.0, 1200.0, 1600.0),
                           ((1700.0, 1726.0), (200.0, 226.0)) * 2, strict=True):
        walls += [Box(min=(x, 0.0, 0.0), max=(x + 40.0, lo, 500.0)),
                  Box(min=(x, hi, 0.0), max=(x + 40.0, 2000.0, 500.0))]
    problem = Problem.from_scenario(dataclasses.replace(wall_gap(), name="slalom",
                                                        obstacles=tuple(walls)))
    levels = [p.n_control for p in escalation(problem, ESCALATION_GROWTH, ESCALATION_STEPS)]
    assert levels[:4] == [14, 21, 32, 48] and levels[-1] <= len(problem.waypoints)
    sol = ChordRefineSolver(max_growth=ESCALATION_STEPS).solve(problem, seed=0)
    assert sol.evaluation.collision_free and sol.evaluation.metrics.inside_bounds
    assert len(sol.spline.control_points) == 32
    # Scored as optimised: on 16 samples per span of its 32 control points, not the 256 of 14.
    assert sol.history[-1] == pytest.approx(sol.evaluation.total, rel=1e-12)
    assert ChordRefineSolver(max_growth=1).solve(problem, seed=0).evaluation.collision_free \
        is False


# A file's track straight through a tower, and a refinement that cannot move a curve off it.
THROUGH = Scenario("through", ((0, 1000), (0, 1000), (0, 200)), (50, 500, 100), (950, 500, 100),
                   5.0, (Cylinder((500.0, 500.0), 100.0, (0.0, 200.0)),),
                   waypoints=((50, 500, 100), (500, 500, 100), (950, 500, 100)))
FROZEN = RefineConfig(local_iter=0, max_iter=1, max_retries=0)


def test_unsafe_levels_fall_back_on_the_planner_track():
    # Every level is unsafe; the fallback starts from the planner's track around the tower.
    sc, frozen = THROUGH, FROZEN
    problem = Problem.from_scenario(sc)

    def attempt(level):
        res = refine(level, level.spline_from_knots(level.chord_knots()), frozen)
        return res, res.history, res.evaluations

    unsafe, _, used = escalate(problem, attempt, ESCALATION_GROWTH, 1, "test")
    assert not unsafe.safe
    res, history, evaluations = escalate(problem, attempt, ESCALATION_GROWTH, 1, "test",
                                         fallback=RefineConfig())
    assert res.safe and evaluations > used and history[-1] == res.cost
    metrics = evaluate(problem.with_n_control(res.spline.n_control), res.spline).metrics
    assert metrics.collision_free and metrics.min_clearance_m >= sc.buffer


def _staircase_maze(steps: int = 8, cell: float = 11.0, buffer: float = 5.0) -> Scenario:
    """A one-cell corridor turning 90 degrees at every cell, 1 m wider than twice the buffer,
    its track through the cell centres given (the planner's grid finds no way through)."""
    path = [c for k in range(steps) for c in ((k, k), (k + 1, k))] + [(steps, steps)]
    free, n = set(path), steps + 1
    walls = [Box(min=(i * cell, j * cell, 0.0), max=((i + 1) * cell, (j + 1) * cell, 80.0))
             for i in range(n) for j in range(n) if (i, j) not in free]
    track = tuple(((i + 0.5) * cell, (j + 0.5) * cell, 30.0) for i, j in path)
    return Scenario("staircase", ((0.0, n * cell), (0.0, n * cell), (0.0, 60.0)), track[0],
                    track[-1], buffer, tuple(walls), waypoints=track)


def test_a_maze_capped_by_its_waypoints_is_made_safe_from_the_split_track():
    # Escalation stops at the track's 17 waypoints, where the fit interpolates them and
    # overshoots every corner; the fit to the split track follows them, with more points.
    problem = Problem.from_scenario(_staircase_maze())

    def attempt(level):
        res = refine(level, level.spline_from_knots(level.chord_knots()), RefineConfig())
        return res, res.history, res.evaluations

    capped, _, _ = escalate(problem, attempt, ESCALATION_GROWTH, ESCALATION_STEPS, "test")
    assert not capped.safe and capped.spline.n_control <= len(problem.waypoints)
    res, history, _ = escalate(problem, attempt, ESCALATION_GROWTH, ESCALATION_STEPS, "test",
                               fallback=RefineConfig())
    assert res.safe and res.spline.n_control > len(problem.waypoints)
    assert history[-1] == res.cost
    metrics = evaluate(problem.with_n_control(res.spline.n_control), res.spline).metrics
    assert metrics.collision_free and metrics.inside_bounds


def test_dense_track_splits_the_same_polyline(problem):
    track = dense_track(problem, 200)
    assert track is not None and len(track.waypoints) - 1 >= 400
    assert track.scenario == problem.scenario and track.cost_config == problem.cost_config
    # The same polyline: every vertex kept, in order, and no length added.
    keep = [np.flatnonzero((track.waypoints == w).all(axis=1))[0] for w in problem.waypoints]
    assert np.all(np.diff(keep) > 0)
    assert track.raw_length_m == pytest.approx(problem.raw_length_m, rel=1e-12)
    assert dense_track(problem, (len(problem.waypoints) - 1) // 2) is None


def test_planner_track_is_dense_and_clear(problem):
    track = planner_track(problem, 40)
    assert track is not None and len(track.waypoints) >= 80
    assert track.spline == problem.spline and track.cost_config == problem.cost_config
    assert track.scenario.field.distances(track.waypoints).min() >= problem.scenario.buffer


def test_a_planned_track_split_finely_enough_is_not_refined_twice(problem):
    # The problem's track is the planner's, in more than 2 x 14 pieces already (the top level
    # with max_growth 0): neither fallback would start from another track.
    calls = []

    def attempt(level):
        res = refine(level, level.spline_from_knots(level.chord_knots()), FROZEN)
        calls.append(level.n_control)
        return res, res.history, res.evaluations

    sc = dataclasses.replace(problem.scenario, obstacles=THROUGH.obstacles, name="tower")
    tower = Problem.from_scenario(sc)
    res, _, evaluations = escalate(tower, attempt, ESCALATION_GROWTH, 0, "test",
                                   fallback=RefineConfig())
    assert not res.safe and calls == [14] and evaluations == res.evaluations


@pytest.mark.parametrize("method", ["ga+refine", "ppo+refine"])
def test_refining_solvers_leave_a_track_through_an_obstacle(method):
    from agents.ga import GAConfig, GARefineSolver
    from agents.learned import PPORefineSolver

    solver = (GARefineSolver(ga=GAConfig(population=8, generations=2), refine=FROZEN,
                             max_growth=0, polish_rounds=0)
              if method == "ga+refine" else PPORefineSolver(config=FROZEN, max_growth=0))
    problem = Problem.from_scenario(THROUGH)
    sol = solver.solve(problem, seed=3)
    assert sol.evaluation.collision_free and sol.evaluation.metrics.inside_bounds
    assert evaluate(problem, sol.spline) == sol.evaluation  # the solution file's invariant
    again = solver.solve(problem, seed=3)
    np.testing.assert_array_equal(again.spline.control_points, sol.spline.control_points)
