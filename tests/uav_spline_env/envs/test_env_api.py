"""Registration, checkers, spaces, options, rendering, pickling of the two envs."""

from __future__ import annotations

import pickle
import re
import subprocess
import sys
import warnings

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest
from conftest import IDS
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from uav_spline_env.config import SplineConfig
from uav_spline_env.envs import ENV_IDS, register_envs
from uav_spline_env.envs.uav_spline import UavSplineEnv
from uav_spline_env.envs.uav_spline_place import UavSplinePlaceEnv
from uav_spline_env.io import save_scenario, scenario_to_dict
from uav_spline_env.scenarios import TEST_SEEDS, TRAIN_SEEDS, paper_like


def test_fresh_process_make() -> None:
    code = (
        "import gymnasium as gym\n"
        "env = gym.make('uav_spline_env:UavSpline-v0', bank_size=1)\n"
        "obs, info = env.reset(seed=0)\n"
        "assert env.observation_space.contains(obs)\n"
        "assert env.spec.max_episode_steps is None and env.unwrapped.horizon == 50\n"
        "env2 = gym.make('uav_spline_env:UavSplinePlace-v0', bank_size=1)\n"
        "env2.reset(seed=0)\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_registration_is_idempotent() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        register_envs()
        register_envs()
    for env_id, kw in ENV_IDS.items():
        assert gym.registry[env_id].entry_point == kw["entry_point"]
    assert gym.registry["UavSpline-v0"].max_episode_steps is None  # the env's horizon is


def test_the_horizon_kwarg_sets_the_episode_length() -> None:
    env = gym.make(IDS[0], bank_size=1, horizon=4)
    env.reset(seed=0)
    for t in range(4):
        obs, _, term, trunc, info = env.step(env.action_space.sample())
        assert not term and trunc == (t == 3)
    assert "metrics" in info and "collision_free" in info  # the final step's
    env.close()
    venv = gym.make_vec(IDS[0], num_envs=2, vectorization_mode="vector_entry_point",
                        bank_size=1, horizon=4)
    assert venv.unwrapped.max_episode_steps == 4
    venv.close()
    with pytest.raises(ValueError, match="horizon"):
        gym.make(IDS[0], bank_size=1, horizon=0)


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_checker_default_kwargs(env_id: str) -> None:
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize(
    "env_id, kwargs",
    [
        (IDS[0], {"action_mode": "control_points"}),
        (IDS[0], {"action_mode": "both", "reward_mode": "improvement"}),
        (IDS[0], {"reward_mode": "linear", "render_mode": "rgb_array"}),
        (IDS[1], {"reward_mode": "linear", "render_mode": "rgb_array"}),
    ],
)
def test_gymnasium_checker_variants(make_env, env_id: str, kwargs: dict) -> None:
    env = make_env(env_id, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_checker(make_env, env_id: str) -> None:
    env = make_env(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True)
        sb3_check_env(env.unwrapped, warn=True)


def test_spaces_and_layout(make_env) -> None:
    env = make_env(IDS[0]).unwrapped
    assert env.action_space.shape == (10,) and env.action_space.dtype == np.float32
    assert env.observation_space.shape == (115,) and env.observation_space.dtype == np.float32
    assert list(env.obs_layout) == ["knots", "path", "spline", "global"]
    both = make_env(IDS[0], action_mode="both").unwrapped
    assert both.action_space.shape == (10 + 36,)
    assert both.observation_space.shape == (151,)
    cp = make_env(IDS[0], action_mode="control_points", n_control=10).unwrapped
    assert cp.action_space.shape == (24,) and cp.observation_space.shape == (6 + 96 + 9 + 24,)
    place = make_env(IDS[1]).unwrapped
    assert place.action_space.shape == (11,) and place.observation_space.shape == (168,)
    for e in (env, both, cp, place):
        assert (e.action_space.low == -1).all() and (e.action_space.high == 1).all()
        assert (e.observation_space.low == -1).all() and (e.observation_space.high == 1).all()
        sizes = sum(s.stop - s.start for s in e.obs_layout.values())
        assert sizes == e.observation_space.shape[0]


@pytest.mark.parametrize("env_id", IDS)
def test_obs_size_independent_of_scenario(make_env, env_id: str) -> None:
    env = make_env(env_id)
    shapes = set()
    for n_obs in (0, 5, 35):
        sc = paper_like(3, n_obstacles=n_obs)
        obs, _ = env.reset(options={"scenario": sc})
        shapes.add(obs.shape)
        assert env.observation_space.contains(obs)
    assert len(shapes) == 1


def test_reset_options_pin_scenario(make_env, tmp_path) -> None:
    env = make_env(IDS[0])
    sc = paper_like(7, n_obstacles=10)
    path = tmp_path / "s.json"
    save_scenario(sc, path)
    results = []
    for item in (sc, scenario_to_dict(sc), str(path), path):
        obs, info = env.reset(options={"scenario": item})
        assert info["scenario"] == sc.name
        results.append(obs)
    for obs in results[1:]:
        np.testing.assert_array_equal(obs, results[0])
    _, info = env.reset(options={"index": 1})
    assert info["scenario"] == paper_like(TRAIN_SEEDS[1]).name
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"scenaro": sc})
    for index in (5, 1.7, True, "a", float("nan")):  # 1.7 was taken as 1, True as 1
        with pytest.raises(ValueError, match="reset option 'index' must be an integer"):
            env.reset(options={"index": index})
    with pytest.raises(ValueError, match="reset options must be a dict"):
        env.reset(options=[1])


@pytest.mark.parametrize("env_id", IDS)
def test_scenarios_from_a_folder(env_id: str, tmp_path, monkeypatch) -> None:
    names = []
    for seed in (3, 1, 2):
        sc = paper_like(seed, n_obstacles=8)
        save_scenario(sc, tmp_path / f"{sc.name}.json")
        names.append(sc.name)
    env = gym.make(env_id, scenarios=str(tmp_path))
    seen = [env.reset(options={"index": i})[1]["scenario"] for i in range(3)]
    assert seen == sorted(names)  # files in name order
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no \\*.json"):
        gym.make(env_id, scenarios=str(tmp_path / "empty"))
    # A folder named like a suite is the folder, as for `uav-spline compare --scenarios`.
    (tmp_path / "paper5").mkdir()
    save_scenario(paper_like(4, n_obstacles=8), tmp_path / "paper5" / "only.json")
    monkeypatch.chdir(tmp_path)
    assert len(gym.make(env_id, scenarios="paper5").unwrapped.source) == 1


@pytest.mark.parametrize("env_id", IDS)
def test_reset_option_problem(make_env, env_id: str) -> None:
    from uav_spline_env.config import CostConfig, CostWeights
    from uav_spline_env.problem import Problem

    env = make_env(env_id)
    sc = paper_like(7, n_obstacles=10)
    by_scenario, _ = env.reset(options={"scenario": sc})
    by_problem, info = env.reset(options={"problem": Problem.from_scenario(sc)})
    np.testing.assert_array_equal(by_problem, by_scenario)
    # The problem's own settings are used: other weights, another J0.
    heavy = Problem.from_scenario(sc, cost_config=CostConfig(weights=CostWeights(length=50.0)))
    _, info_heavy = env.reset(options={"problem": heavy})
    assert info_heavy["J0"] > info["J0"]
    with pytest.raises(ValueError, match="control points"):
        env.reset(options={"problem": Problem.from_scenario(sc, spline=SplineConfig(n_control=9))})
    with pytest.raises(ValueError, match="of degree 2, the env 14 of degree 3"):
        env.reset(options={"problem": Problem.from_scenario(
            sc, spline=SplineConfig(n_control=14, degree=2))})
    with pytest.raises(ValueError, match="must be a Problem"):
        env.reset(options={"problem": sc})
    with pytest.raises(ValueError, match="not several"):
        env.reset(options={"problem": heavy, "index": 0})


def test_splits_are_disjoint(make_env) -> None:
    train = make_env(IDS[0], bank_size=2)
    test = make_env(IDS[0], split="test", bank_size=2)
    names_train = {train.reset(options={"index": i})[1]["scenario"] for i in range(2)}
    names_test = {test.reset(options={"index": i})[1]["scenario"] for i in range(2)}
    assert names_train == {paper_like(s).name for s in TRAIN_SEEDS[:2]}
    assert names_test == {paper_like(s).name for s in TEST_SEEDS[:2]}
    with pytest.raises(ValueError, match="split"):
        UavSplineEnv(split="validation")


def test_bad_kwargs() -> None:
    with pytest.raises(ValueError, match="action_mode"):
        UavSplineEnv(action_mode="knot")
    with pytest.raises(ValueError, match="reward_mode"):
        UavSplineEnv(reward_mode="improvement-ish")
    with pytest.raises(ValueError, match="reward_mode"):
        UavSplinePlaceEnv(reward_mode="improvement")
    with pytest.raises(ValueError, match="bank_size"):
        UavSplineEnv(bank_size=0)
    with pytest.raises(ValueError, match="render_mode"):
        UavSplineEnv(render_mode="ansi")
    with pytest.raises(ValueError, match="alpha"):
        UavSplinePlaceEnv(alpha=float("nan"))
    with pytest.raises(ValueError, match="unknown cost preset"):
        UavSplineEnv(cost="fast")


@pytest.mark.parametrize("kwargs, needle", [
    # Truncated or failing inside numpy before: each is named, whatever the type.
    ({"n_control": 5.7}, "n_control must be an integer"),
    ({"n_control": float("nan")}, "n_control must be an integer"),
    ({"n_control": 10**6}, "n_control must be an integer in 5..1000"),
    ({"horizon": 2.7}, "horizon must be an integer"),
    ({"horizon": float("inf")}, "horizon must be an integer"),
    ({"bank_size": 2.5}, "bank_size must be an integer"),
    ({"bank_size": "2"}, "bank_size must be an integer"),
    ({"bank_size": True}, "bank_size must be an integer"),
    ({"n_bins": 1.5}, "n_bins must be an integer"),
    ({"knot_step_fraction": "0.5"}, "knot_step_fraction must be a finite number"),
    # An infinite step times a zero action is NaN: the env used to fail mid-episode.
    ({"action_mode": "control_points", "max_offset_step_m": float("inf")},
     "max_offset_step_m must be a finite number"),
    ({"max_offset_m": float("inf")}, "max_offset_m must be a finite number"),
    ({"max_offset_step_m": 1e300}, "max_offset_step_m must be a finite number"),
])
def test_numeric_kwargs_are_checked_by_name(kwargs, needle) -> None:
    with pytest.raises(ValueError, match=re.escape(needle)):
        UavSplineEnv(**kwargs)


def test_place_env_alpha_is_bounded_and_integral_floats_are_taken() -> None:
    for alpha in (float("nan"), "1", 0.0, 1e6):
        with pytest.raises(ValueError, match="alpha must be a finite number"):
            UavSplinePlaceEnv(alpha=alpha)
    for alpha in (10**400, float("inf")):  # a huge int overflowed math.isfinite
        with pytest.raises(ValueError, match="alpha must be a finite number"):
            UavSplinePlaceEnv(alpha=alpha)
    env = UavSplinePlaceEnv(bank_size=2.0, n_bins=16.0)  # as YAML's !!float gives them
    assert env.source.n_bins == 16 and len(env.source) == 2
    env = UavSplineEnv(bank_size=2, n_control=14.0, action_mode="both", horizon=3.0)
    assert env.action_space.shape == (10 + 36,) and env.horizon == 3


def test_vector_env_counts_are_checked_by_name() -> None:
    from uav_spline_env.envs.vector import UavSplineVectorEnv

    for kwargs, needle in [({"num_envs": 2.5}, "num_envs must be an integer"),
                           ({"num_envs": 2, "horizon": 2.7}, "horizon must be an integer"),
                           ({"num_envs": 2, "max_episode_steps": 1.9},
                            "max_episode_steps must be an integer")]:
        with pytest.raises(ValueError, match=needle):  # each was truncated
            UavSplineVectorEnv(bank_size=2, **kwargs)


def test_step_after_the_episode_ended_raises() -> None:
    for env in (UavSplineEnv(bank_size=1, horizon=2), UavSplinePlaceEnv(bank_size=1)):
        env.reset(seed=0)
        done = False
        while not done:
            *_, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape))
            done = terminated or truncated
        with pytest.raises(gym.error.ResetNeeded):
            env.step(np.zeros(env.action_space.shape))
        env.reset(seed=1)
        env.step(np.zeros(env.action_space.shape))  # a new episode steps again


def test_step_before_reset_raises() -> None:
    with pytest.raises(gym.error.ResetNeeded):
        UavSplineEnv(bank_size=1).step(np.zeros(10))
    with pytest.raises(gym.error.ResetNeeded):
        UavSplinePlaceEnv(bank_size=1).step(np.zeros(11))


@pytest.mark.parametrize("env_id", IDS)
def test_nan_and_inf_actions_raise_naming_index(make_env, env_id: str) -> None:
    env = make_env(env_id)
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, dtype=np.float32)
    a[3] = np.nan
    with pytest.raises(ValueError, match=r"action\[3\]"):
        env.step(a)
    a[3], a[5] = 0.0, -np.inf
    with pytest.raises(ValueError, match=r"action\[5\]"):
        env.step(a)
    for bad in (a.astype(complex), np.full(a.shape, "a")):
        with pytest.raises(ValueError, match="action must hold real numbers"):
            env.step(bad)


@pytest.mark.parametrize("env_id", IDS)
def test_huge_finite_actions_are_clipped_without_a_warning(make_env, env_id: str) -> None:
    env = make_env(env_id)
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's overflow in the finiteness test
        env.step(np.full(env.action_space.shape, 1e308))


@pytest.mark.parametrize("env_id", IDS)
def test_out_of_range_actions_are_clipped(make_env, env_id: str) -> None:
    a, b = make_env(env_id), make_env(env_id)
    rng = np.random.default_rng(1)
    a.reset(seed=3)
    b.reset(seed=3)
    for _ in range(5 if env_id == IDS[0] else 1):
        act = rng.uniform(-50, 50, a.action_space.shape).astype(np.float32)
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(np.clip(act, -1, 1))
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb


def test_info_contents_and_final_metrics(make_env) -> None:
    env = make_env(IDS[0], horizon=3, max_episode_steps=3)
    obs, info = env.reset(seed=0)
    assert {"J", "J0", "terms", "scenario"} <= set(info) and "metrics" not in info
    assert info["J"] == info["J0"]
    for t in range(3):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert isinstance(r, float) and not term
        assert trunc == (t == 2)
        assert ("metrics" in info) == (t == 2)
        assert set(info["terms"]) == {
            "data",
            "curvature",
            "dynamics",
            "length",
            "knots",
            "obstacle",
        }
    assert isinstance(info["collision_free"], bool)
    assert info["collision_free"] == (info["metrics"]["min_clearance_m"] >= 5.0)
    assert obs[env.unwrapped.obs_layout["global"]][-1] == 1.0  # step fraction
    always = make_env(IDS[0], info_metrics="always")
    assert "metrics" in always.reset(seed=0)[1]
    never = make_env(IDS[0], info_metrics="never", horizon=1)
    never.reset(seed=0)
    assert "metrics" not in never.step(never.action_space.sample())[-1]
    place = make_env(IDS[1], info_metrics="final")
    place.reset(seed=0)
    info = place.step(place.action_space.sample())[-1]
    assert "collision_free" in info and info["knots"].shape == (10,)


def test_reward_modes_consistent(make_env) -> None:
    kw = {"horizon": 20, "info_metrics": "never"}
    envs = {m: make_env(IDS[0], reward_mode=m, **kw) for m in ("cost", "improvement", "linear")}
    for e in envs.values():
        e.reset(seed=5)
    acts = np.random.default_rng(2).uniform(-1, 1, (20, 10))
    total_improvement = 0.0
    for a in acts:
        out = {m: e.step(a) for m, e in envs.items()}
        j, j0 = out["cost"][-1]["J"], out["cost"][-1]["J0"]
        assert out["cost"][1] == pytest.approx(np.clip(np.log(j0 / j), -10, 10))
        assert out["linear"][1] == pytest.approx(-min(j / j0, 10.0))
        total_improvement += out["improvement"][1]
    # Improvements telescope to the final cost reward.
    assert total_improvement == pytest.approx(out["cost"][1], abs=1e-9)


def test_chord_start_and_zero_place_action(make_env) -> None:
    env = make_env(IDS[1])
    obs, info = env.reset(seed=0)
    u = env.unwrapped
    chord = u.problem.chord_knots()
    np.testing.assert_array_equal(u.entry.chord_knots, chord)
    np.testing.assert_array_equal(obs[u.obs_layout["knots"]], (2 * chord - 1).astype(np.float32))
    _, r, term, trunc, info = env.step(np.zeros(11, dtype=np.float32))
    assert term and not trunc
    assert r == 0.0 and info["J"] == info["J0"]
    np.testing.assert_array_equal(info["knots"], chord)


@pytest.mark.parametrize("mode", ["rgb_array", "human"])
@pytest.mark.parametrize("env_id", IDS)
def test_render(make_env, env_id: str, mode: str, monkeypatch) -> None:
    import matplotlib

    matplotlib.use("Agg")
    if mode == "human":
        import matplotlib.pyplot as plt

        monkeypatch.setattr(plt, "pause", lambda *_: None)
    env = make_env(env_id, render_mode=mode)
    env.reset(seed=0)
    frame = env.render()
    if mode == "rgb_array":
        assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
        env.step(env.action_space.sample())
        assert env.render().shape == frame.shape
    else:
        assert frame is None
        assert env.unwrapped._fig is not None
    env.close()
    env.close()  # twice is fine


@pytest.mark.parametrize("dumps", [pickle.dumps, cloudpickle.dumps])
@pytest.mark.parametrize("env_id", IDS)
def test_pickle_mid_episode(make_env, env_id: str, dumps) -> None:
    env = make_env(env_id).unwrapped
    env.reset(seed=4)
    if env_id == IDS[0]:
        env.step(np.full(10, 0.5, dtype=np.float32))
    clone = pickle.loads(dumps(env))
    a = np.linspace(-1, 1, env.action_space.shape[0]).astype(np.float32)
    o1, r1, *_ = env.step(a)
    o2, r2, *_ = clone.step(a)
    np.testing.assert_array_equal(o1, o2)
    assert r1 == r2
    # The clone's generator continues identically too.
    np.testing.assert_array_equal(env.reset()[0], clone.reset()[0])
    clone.close()
    clone.close()


def test_unknown_scenario_type() -> None:
    env = UavSplineEnv(bank_size=1)
    with pytest.raises(TypeError, match="scenario"):
        env.reset(options={"scenario": 42})


def test_record_video(make_env, tmp_path) -> None:
    pytest.importorskip("moviepy")
    env = make_env(IDS[0], render_mode="rgb_array", horizon=3, max_episode_steps=3)
    env = gym.wrappers.RecordVideo(env, str(tmp_path), disable_logger=True)
    env.reset(seed=0)
    for _ in range(3):
        env.step(env.action_space.sample())
    env.close()
    assert list(tmp_path.glob("*.mp4"))
