"""The shipped PPO knot policy and the learned solvers."""

import dataclasses
import pickle
import re

import numpy as np
import pytest

from agents import learned
from agents.learned import (
    DEFAULT_POLICY_DIR,
    DEFAULT_REFINE_POLICY_DIR,
    KnotPolicy,
    PPORefineEnvSolver,
    PPOSolver,
    load_policy,
)
from agents.refine import RefineConfig
from agents.registry import SolverUnavailable, make_solver
from agents.warp import WARP_GAINS, WARP_WIDTHS
from uav_spline_env.config import CostConfig
from uav_spline_env.io import scenario_from_dict
from uav_spline_env.metrics import TOLERANCE_M
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import bank, paper_like


@pytest.fixture(scope="module")
def test_problems():
    return [Problem.from_scenario(s) for s in bank("test", 16)]


def test_shipped_policy_is_small_and_loads():
    files = [p for p in DEFAULT_POLICY_DIR.iterdir() if p.is_file()]
    assert {"model.zip", "vecnormalize.pkl", "config.json"} <= {p.name for p in files}
    assert sum(p.stat().st_size for p in files) < 5 * 2**20
    policy = load_policy()
    assert policy.n_control == 14


def test_shipped_policy_beats_chord_on_the_test_split(test_problems):
    # The deterministic policy alone, on scenarios it never trained on.
    ppo, chord = make_solver("ppo-greedy"), make_solver("chord")
    ratios = np.array([ppo.solve(p).evaluation.total / chord.solve(p).evaluation.total
                       for p in test_problems])
    assert np.median(ratios) < 1.0
    assert np.exp(np.log(ratios).mean()) < 1.0  # geometric mean: better on the whole


def test_sampling_keeps_the_best_placement(test_problems):
    greedy, sampled = make_solver("ppo-greedy"), make_solver("ppo")
    assert sampled.samples > 1 and greedy.samples == 1
    for p in test_problems[:6]:
        g, s = greedy.solve(p), sampled.solve(p, seed=3)
        # The mean action is candidate 0, so sampling never loses to it.
        assert s.evaluation.total <= g.evaluation.total * (1 + 1e-9)
        # The draws, then up to two rounds of knot warping of one batch each.
        warped, batch = s.evaluations - sampled.samples, WARP_WIDTHS.size * WARP_GAINS.size
        assert warped in (0, batch, 2 * batch) and g.evaluations == 1
        np.testing.assert_array_equal(s.spline.knots, sampled.solve(p, seed=3).spline.knots)


def test_sampling_never_loses_to_the_chord_knots(test_problems):
    # The chord-length knots are one of ppo's placements, so it is never worse than the chord
    # baseline (the policy's draws alone were on several unseen layouts).
    ppo, chord = make_solver("ppo"), make_solver("chord")
    # An empty airspace, where the chord fit is all but optimal: the policy's draws alone
    # were 2.7 % worse than it.
    climb = Problem.from_scenario(scenario_from_dict(dict(
        name="climb", bounds=[[0, 300], [0, 300], [0, 400]], start=[150, 150, 10],
        goal=[150, 150, 390], obstacles=[])))
    for p in [climb, *test_problems[:8]]:
        assert ppo.solve(p).evaluation.total <= chord.solve(p).evaluation.total * (1 + 1e-9)
    no_chord = PPOSolver(chord=False, samples=2, local_fraction=0.0, warp_rounds=0)
    assert no_chord.best_knots(test_problems[0], np.random.default_rng(0))[1] == 2


def test_second_round_searches_around_the_first_rounds_best(test_problems, cost_batches):
    solver = PPOSolver(samples=48, warp_rounds=0)
    p = test_problems[0]
    knots, scored = solver.best_knots(p, np.random.default_rng(5))
    batches = list(cost_batches)  # the solver's own calls, before the checks below add any
    # 32 in round one (the mean, the chord knots scored for the observation, 30 draws), 16 in
    # round two; the result is the lowest J of both rounds and the chord knots.
    assert [len(b) for b in batches] == [31, 16] and scored == 48
    j = [p.cost_of_knots(b)[0].total for b in batches]
    j_chord = p.cost_of_knots(p.chord_knots()[None])[0].total[0]
    j_best = p.cost_of_knots(knots[None])[0].total[0]
    assert j_best == pytest.approx(min(j[0].min(), j[1].min(), j_chord), rel=1e-12)
    # Round two lies near round one's best placement, closer than round one's own spread.
    best_first = batches[0][np.argmin(j[0])]
    spread = np.abs(batches[0] - batches[0][0]).mean()
    assert np.abs(batches[1] - best_first).mean() < spread
    single = PPOSolver(samples=48, local_fraction=0.0, warp_rounds=0)
    assert single.best_knots(p, np.random.default_rng(5))[1] == 48


def test_knot_warping_after_the_draws_only_lowers_j(test_problems):
    warped, plain = PPOSolver(), PPOSolver(warp_rounds=0)
    batch = WARP_WIDTHS.size * WARP_GAINS.size
    gains = []
    for p in test_problems[:6]:
        a, b = warped.solve(p, seed=1), plain.solve(p, seed=1)
        # The same draws (warping draws no random numbers), then only improvements kept.
        assert a.evaluation.total <= b.evaluation.total
        assert a.evaluations - b.evaluations in (0, batch, 2 * batch)
        gains.append(b.evaluation.total / a.evaluation.total)
    assert max(gains) > 1.05  # it finds better knots on these dense layouts
    # ppo+refine refines the warped knots; ppo+ga's GA does its own search from the draws.
    assert make_solver("ppo+refine").placer.warp_rounds == warped.warp_rounds
    assert make_solver("ppo+ga").placer.warp_rounds == 0


def test_no_shortcut_when_the_cost_samples_too_few_for_the_bound():
    # With 32 cost samples the trapezoidal length may fall short of the bound by over 1 %.
    coarse = CostConfig(n_samples=32, samples_per_span=1)
    clear = Problem.from_scenario(paper_like(11, n_obstacles=0), cost_config=coarse)
    assert len(clear.sample_params) < 64
    assert make_solver("ppo").solve(clear).evaluations > 1


def test_no_second_round_round_the_chord_knots(cost_batches):
    # An empty airspace with the shortcut off: none of the policy's 26 placements beats the
    # chord-length knots, so the solve ends after round one (and with nothing to avoid,
    # there is no warping).
    clear = Problem.from_scenario(paper_like(11, n_obstacles=0))
    solver = PPOSolver(certify=0.0)
    spline, scored = solver.best_spline(clear, np.random.default_rng(0))
    assert [len(b) for b in cost_batches] == [26] and scored == 27
    np.testing.assert_array_equal(spline.interior_knots, clear.chord_knots())
    assert spline.control_points.flags.writeable  # a copy, not the observation's array


def test_a_chord_fit_at_the_lower_bound_is_kept_without_inference(monkeypatch):
    # An empty airspace: the chord fit of the straight track is within 1 % of J's bound.
    clear = Problem.from_scenario(paper_like(11, n_obstacles=0))
    ppo = make_solver("ppo")
    sol = ppo.solve(clear)
    chord = make_solver("chord").solve(clear)
    assert sol.evaluations == 1 and sol.spline.control_points.flags.writeable
    np.testing.assert_array_equal(sol.spline.knots, chord.spline.knots)
    np.testing.assert_allclose(sol.spline.control_points, chord.spline.control_points)
    # Without the shortcut the policy samples its placements, and gains under 1 %.
    full = PPOSolver(certify=0.0).solve(clear)
    assert full.evaluations > 1
    assert full.evaluation.total >= sol.evaluation.total / 1.01
    # A track that bends round obstacles is not certified.
    bent = Problem.from_scenario(paper_like(11))
    assert ppo.solve(bent).evaluations >= ppo.samples

    def no_inference(*args, **kwargs):
        raise RuntimeError("inference")

    monkeypatch.setattr(KnotPolicy, "distribution", no_inference)
    assert ppo.solve(clear).evaluations == 1
    # The greedy policy is the policy alone, on every problem (as `uav-spline evaluate` runs it).
    for greedy in (make_solver("ppo-greedy"), PPOSolver(samples=1)):
        with pytest.raises(RuntimeError, match="inference"):
            greedy.solve(clear)


def test_refine_starts_once_from_the_chord_knots_when_ppo_kept_them(monkeypatch):
    starts = []
    real = learned.refine

    def counted(problem, spline, config=None):
        starts.append(spline.interior_knots)
        return real(problem, spline, config)

    monkeypatch.setattr(learned, "refine", counted)
    clear = Problem.from_scenario(paper_like(11, n_obstacles=0))
    sol = make_solver("ppo+refine").solve(clear)
    assert len(starts) == 1 and sol.evaluation.collision_free
    np.testing.assert_array_equal(starts[0], clear.chord_knots())
    starts.clear()
    make_solver("ppo+refine").solve(Problem.from_scenario(paper_like(11)))
    assert len(starts) == 2  # the policy's knots, then the chord knots


def test_decoding_settings_are_checked():
    for bad in (dict(samples=0), dict(samples=40.5), dict(temperatures=()),
                dict(temperatures=(-1.0,)), dict(local_fraction=1.0),
                dict(local_temperature=-0.5), dict(certify=-0.01), dict(warp_rounds=-1),
                dict(warp_rounds=1.5)):
        with pytest.raises(ValueError):
            PPOSolver(**bad)
    assert PPOSolver(samples=40.0).samples == 40


def test_policy_is_deterministic_and_knots_valid(test_problems):
    solver = PPOSolver()
    for p in test_problems[:4]:
        a, b = solver.solve(p), solver.solve(p)
        np.testing.assert_array_equal(a.spline.knots, b.spline.knots)
        gaps = np.diff(np.r_[0.0, a.spline.interior_knots, 1.0])
        assert np.all(gaps >= p.min_gap - 1e-12)


@pytest.mark.parametrize("model_dir", [DEFAULT_POLICY_DIR, DEFAULT_REFINE_POLICY_DIR])
def test_numpy_actor_matches_torch(model_dir):
    policy = load_policy(model_dir)
    assert policy.actor is not None  # both shipped policies are plain MLPs
    with_torch = dataclasses.replace(policy, actor=None)
    rng = np.random.default_rng(0)
    for _ in range(10):
        obs = rng.uniform(-1, 1, policy.obs_mean.shape).astype(np.float32)
        mean, std = policy.action_distribution(obs)
        ref_mean, ref_std = with_torch.action_distribution(obs)
        np.testing.assert_allclose(mean, ref_mean, atol=1e-5)
        np.testing.assert_allclose(std, ref_std, rtol=1e-6)


def test_refine_env_policy_improves_on_chord_and_is_deterministic(test_problems):
    solver, chord = PPORefineEnvSolver(), make_solver("chord")
    ratios = []
    for p in test_problems[:6]:
        a, b = solver.solve(p), solver.solve(p)
        np.testing.assert_array_equal(a.spline.knots, b.spline.knots)
        assert a.evaluations == solver.env.horizon + 1
        # The chord fit is the episode's start, so the best spline is never worse.
        ratios.append(a.evaluation.total / chord.solve(p).evaluation.total)
    assert max(ratios) <= 1 + 1e-9
    assert np.median(ratios) < 1.0


def test_refine_env_policy_trained_with_info_metrics_loads(tmp_path):
    import json
    import shutil

    folder = tmp_path / "pol"
    shutil.copytree(DEFAULT_REFINE_POLICY_DIR, folder)
    cfg = json.loads((folder / "config.json").read_text())
    cfg["hyperparams"]["env_kwargs"]["info_metrics"] = "final"
    (folder / "config.json").write_text(json.dumps(cfg))
    assert PPORefineEnvSolver(model_dir=str(folder)).env.info_metrics == "never"


def test_refine_env_refuses_a_placement_policy():
    with pytest.raises(SolverUnavailable, match="UavSpline-v0"):
        PPORefineEnvSolver(model_dir=str(DEFAULT_POLICY_DIR))


@pytest.mark.parametrize(
    "method", ["ppo", "ppo-greedy", "ppo+refine", "ppo+ga", "ppo-refine-env"]
)
def test_learned_solutions_are_valid(test_problems, method):
    solver = make_solver(method)
    p = test_problems[0]
    sol = solver.solve(p, seed=0)
    s = sol.spline
    np.testing.assert_allclose(s(np.array([0.0, 1.0])), [p.scenario.start, p.scenario.goal],
                               atol=1e-9)
    assert sol.method == method and sol.compute_time_s > 0 and sol.evaluations >= 1
    m = sol.evaluation.metrics
    assert m.collision_free == (m.min_clearance_m >= p.scenario.buffer - TOLERANCE_M)
    if method == "ppo+refine":
        assert m.collision_free and m.inside_bounds
        assert sol.evaluation.total <= make_solver("ppo").solve(p).evaluation.total + 1e-9


def test_placement_solver_refuses_a_refine_env_policy():
    with pytest.raises(SolverUnavailable, match="UavSplinePlace-v0"):
        PPOSolver(model_dir=str(DEFAULT_REFINE_POLICY_DIR))


def _policy_copy(tmp_path, name="pol"):
    import shutil

    folder = tmp_path / name
    shutil.copytree(DEFAULT_POLICY_DIR, folder)
    return folder


def test_policy_loads_by_relative_path_from_anywhere(tmp_path, monkeypatch):
    import json

    folder = _policy_copy(tmp_path)
    # A relative scenario folder in the training kwargs is not needed to load the policy.
    cfg = json.loads((folder / "config.json").read_text())
    cfg["hyperparams"]["env_kwargs"]["scenarios"] = "somewhere/relative"
    (folder / "config.json").write_text(json.dumps(cfg))
    monkeypatch.chdir(tmp_path)
    here = load_policy("pol")
    assert here.path == folder.resolve()
    monkeypatch.chdir(folder)
    assert load_policy(".") is here  # one cache entry per folder, whatever the spelling


def test_policy_fingerprint_follows_its_files(tmp_path):
    # compare's reuse digest includes it: retrained weights in a folder mean new runs.
    import json

    a, b = _policy_copy(tmp_path, "a"), _policy_copy(tmp_path, "b")
    cfg = json.loads((b / "config.json").read_text())
    cfg["note"] = "retrained"
    (b / "config.json").write_text(json.dumps(cfg))
    same, other = PPOSolver(model_dir=str(a)), PPOSolver(model_dir=str(b))
    assert same.fingerprint == PPOSolver().fingerprint
    assert other.fingerprint != same.fingerprint and repr(other) != repr(same)


def _edit_config(folder, edit):
    import json

    cfg = json.loads((folder / "config.json").read_text())
    edit(cfg)
    (folder / "config.json").write_text(json.dumps(cfg))


@pytest.mark.parametrize("damage, message", [
    (lambda f: (f / "config.json").write_text("[1]"), "config.json: expected a JSON object"),
    (lambda f: _edit_config(f, lambda c: c.update(hyperparams=[1, 2])),
     "config.json: hyperparams: expected an object"),
    (lambda f: _edit_config(f, lambda c: c["hyperparams"].update(env_kwargs=[1])),
     "config.json: hyperparams.env_kwargs: expected an object"),
    (lambda f: _edit_config(f, lambda c: c.update(env_id="NoSuchEnv-v0")),
     "config.json: env_id: 'NoSuchEnv-v0' is not a registered environment"),
    (lambda f: _edit_config(f, lambda c: c["hyperparams"]["env_kwargs"].update(n_control="x")),
     "config.json: hyperparams.env_kwargs: invalid literal"),
    (lambda f: _edit_config(f, lambda c: c["hyperparams"]["env_kwargs"].update(bogus=1)),
     "unexpected keyword argument 'bogus'"),
    (lambda f: (f / "vecnormalize.pkl").write_bytes(pickle.dumps({"norm_obs": True})),
     "vecnormalize.pkl: not VecNormalize statistics"),
    (lambda f: (f / "vecnormalize.pkl").write_bytes(b"junk"), "vecnormalize.pkl: cannot read"),
    (lambda f: (f / "model.zip").write_bytes(b"junk"), "model.zip: cannot load"),
])
def test_a_damaged_policy_folder_is_unavailable_with_its_file_named(tmp_path, damage, message):
    folder = _policy_copy(tmp_path)
    damage(folder)
    with pytest.raises(SolverUnavailable, match=re.escape(message)):
        load_policy(folder)


def test_refined_placement_never_keeps_a_cusp_as_safe():
    # An unseen layout where ppo+refine's lowest-J curve stopped and reversed between J's
    # samples (4e16 1/m, collision-free, J 4.2): the dense check must refuse it.
    scenario = scenario_from_dict({
        "name": "obstacle-outside", "bounds": [[0, 500], [0, 500], [0, 100]],
        "start": [10, 250, 50], "goal": [490, 250, 50],
        "obstacles": [
            {"type": "cylinder", "center": [250, 250], "radius": 60, "z": [-100, 500]},
            {"type": "box", "min": [-100, 400, -10], "max": [600, 700, 200]},
        ],
    })
    sol = make_solver("ppo+refine").solve(Problem.from_scenario(scenario), seed=0)
    assert sol.evaluation.metrics.collision_free
    kappa_max = CostConfig().limits.kappa_max_per_m
    assert sol.evaluation.metrics.max_curvature_per_m <= RefineConfig().cusp_factor * kappa_max
