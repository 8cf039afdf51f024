"""`uav-spline train`: a tiny end-to-end run, resume, and the rl-zoo3 hyperparameter file."""

import json
import multiprocessing
import pickle
import re
import shutil
from pathlib import Path

import gymnasium
import numpy as np
import pytest
import yaml

import uav_spline_env  # noqa: F401 - registers the ids
from training.cli import main
from training.errors import InputError
from training.train import HYPERPARAMS_DIR, load_hyperparams, parse_hyperparams


def _small_hyperparams(tmp_path: Path, algo: str, env_id: str, **overrides) -> Path:
    """The project's hyperparameter file with ``overrides`` for ``env_id``, written to tmp."""
    hp = yaml.safe_load((HYPERPARAMS_DIR / f"{algo}.yml").read_text())
    hp[env_id].update(overrides)
    conf = tmp_path / f"{algo}.yml"
    conf.write_text(yaml.safe_dump(hp))
    return conf


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_hyperparameter_files_parse_and_use_registered_ids(algo):
    table = yaml.safe_load((HYPERPARAMS_DIR / f"{algo}.yml").read_text())
    assert table, "empty file"
    for env_id in table:
        assert env_id in gymnasium.registry, env_id
        hp = load_hyperparams(algo, env_id)
        assert isinstance(hp.get("policy_kwargs", {}), dict)
        assert hp["policy"] == "MlpPolicy"


def test_rl_zoo3_values_are_parsed_as_rl_zoo3_does():
    import torch
    from stable_baselines3.common.utils import LinearSchedule

    hp = parse_hyperparams(
        {
            "learning_rate": "lin_3e-4",
            "clip_range": 0.2,
            "ent_coef": "auto_0.1",
            "policy_kwargs": "dict(net_arch=dict(pi=[64], vf=[64]), activation_fn=nn.ReLU, "
                             "optimizer_class=th.optim.Adam, log_std_init=-1.0)",
            "normalize": "dict(norm_obs=True, norm_reward=False, gamma=0.9)",
            "train_freq": [1, "episode"],
        },
        "f.yml: Id",
    )
    assert hp["train_freq"] == (1, "episode")
    assert isinstance(hp["learning_rate"], LinearSchedule)
    assert hp["learning_rate"](1.0) == pytest.approx(3e-4) and hp["learning_rate"](0.0) == 0.0
    assert hp["clip_range"] == 0.2 and hp["ent_coef"] == "auto_0.1"
    assert hp["policy_kwargs"] == {"net_arch": {"pi": [64], "vf": [64]},
                                   "activation_fn": torch.nn.ReLU,
                                   "optimizer_class": torch.optim.Adam, "log_std_init": -1.0}
    assert hp["normalize"]["gamma"] == 0.9
    for entry, message in [
        ({"policy_kwargs": "__import__('os').system('true')"}, "policy_kwargs: cannot parse"),
        ({"policy_kwargs": "dict(activation_fn=os.path)"}, "unknown name"),
        ({"learning_rate": "exp_3e-4"}, "learning_rate: cannot parse"),
        ({"normalize": "[1, 2]"}, "normalize: expected a mapping"),
        ({"frame_stack": 4}, "frame_stack: not supported"),
    ]:
        with pytest.raises(InputError, match=message):
            parse_hyperparams(entry, "f.yml: Id")


def test_tiny_train_then_resume_continues(tmp_path: Path):
    from stable_baselines3 import PPO

    out = tmp_path / "run"
    # The project's hyperparameters with a small rollout, so 512 steps are two updates.
    conf = _small_hyperparams(tmp_path, "ppo", "UavSplinePlace-v0", n_steps=256, batch_size=64,
                              n_epochs=2, env_kwargs={"bank_size": 4})
    common = ["train", "--algo", "ppo", "--env", "UavSplinePlace-v0", "--n-envs", "1",
              "--out", str(out), "--no-progress", "--eval-freq", "256", "--eval-episodes", "2",
              "--checkpoint-freq", "256", "--hyperparams", str(conf)]
    assert main([*common, "--timesteps", "512"]) == 0
    first = PPO.load(out / "model.zip")
    assert first.num_timesteps == 512
    with open(out / "vecnormalize.pkl", "rb") as fh:
        before = pickle.load(fh)
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["num_timesteps"] == 512 and cfg["resumed_at"] is None

    assert main([*common, "--timesteps", "1024", "--resume"]) == 0
    second = PPO.load(out / "model.zip")
    assert second.num_timesteps == 1024
    with open(out / "vecnormalize.pkl", "rb") as fh:
        after = pickle.load(fh)
    # The statistics were restored and kept accumulating, not restarted.
    assert after.obs_rms.count > before.obs_rms.count > 1
    # ... and from new episodes: replaying the first run's would leave the mean unchanged.
    assert np.abs(after.obs_rms.mean - before.obs_rms.mean).max() > 1e-6
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["resumed_at"] == 512 and cfg["num_timesteps"] == 1024
    assert cfg["hyperparams"]["n_envs"] == 1 and cfg["hyperparams"]["n_timesteps"] == 1024
    assert any((out / "checkpoints").glob("model_*_steps.zip"))
    # The evaluation history continues across the resume.
    evals = np.load(out / "eval" / "evaluations.npz")["timesteps"]
    np.testing.assert_array_equal(evals, [256, 512, 768, 1024])

    # A fresh run into the same folder is refused: it would mix with this run's checkpoints.
    assert main([*common, "--timesteps", "512"]) == 2
    # So is a resume that would evaluate on another bank (its history would not compare).
    other = [a if a != "2" else "3" for a in common]  # --eval-episodes 3
    assert main([*other, "--timesteps", "1280", "--resume"]) == 2
    # A damaged history (a save cut short) is started afresh, not a crash.
    (out / "eval" / "evaluations.npz").write_bytes(b"PK\x03\x04 cut short")
    assert main([*common, "--timesteps", "1280", "--resume"]) == 0


def test_short_run_resumes_from_its_final_model(tmp_path: Path, caplog, capsys):
    from stable_baselines3 import PPO

    # A normaliser gamma beside the algorithm's: as in rl-zoo3, the algorithm's wins.
    conf = _small_hyperparams(tmp_path, "ppo", "UavSplinePlace-v0", n_steps=64, batch_size=64,
                              n_epochs=1, env_kwargs={"bank_size": 2},
                              normalize="dict(norm_obs=True, norm_reward=False, gamma=0.5)")
    out = tmp_path / "run"
    # Checkpoint every 10,000 steps: only the final save can be resumed from.
    common = ["train", "--n-envs", "1", "--out", str(out), "--no-progress", "--eval-freq",
              "1000", "--eval-episodes", "1", "--hyperparams", str(conf)]
    assert main([*common, "--timesteps", "128"]) == 0
    with open(out / "vecnormalize.pkl", "rb") as fh:
        assert pickle.load(fh).gamma == 0.99
    recorded = json.loads((out / "config.json").read_text())
    assert recorded["eval_episodes"] == 1 and recorded["hyperparams_file"] == str(conf)
    # The file changes between the runs: the resumed run keeps what it was trained with (the
    # model keeps its saved hyperparameters), and says so.
    (tmp_path / "changed").mkdir()
    changed = _small_hyperparams(tmp_path / "changed", "ppo", "UavSplinePlace-v0", n_steps=64,
                                 batch_size=64, n_epochs=3, learning_rate="lin_1e-2",
                                 env_kwargs={"bank_size": 2})
    resumed = [a if a != str(conf) else str(changed) for a in common]
    with caplog.at_level("WARNING", logger="training.train"):
        assert main([*resumed, "--timesteps", "256", "--resume"]) == 0
    assert "learning_rate, n_epochs" in caplog.text
    model = PPO.load(out / "model.zip")
    assert model.num_timesteps == 256 and model.n_epochs == 1
    # A checkpoint evaluates with the run's config and the statistics saved with it.
    capsys.readouterr()
    assert main(["evaluate", "--model", str(out / "checkpoints" / "model_128_steps.zip"),
                 "--n", "1"]) == 0
    assert "1 scenarios: median J/chord" in capsys.readouterr().out
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["hyperparams"]["n_epochs"] == 1 and cfg["hyperparams"]["learning_rate"] == 3e-4
    assert cfg["hyperparams_file"] == str(conf)
    # The recorded values are all a resume needs: the file may be gone.
    changed.unlink()
    assert main([*resumed, "--timesteps", "320", "--resume"]) == 0
    # Another env or algorithm is refused by name, before anything is built.
    assert main([*common, "--timesteps", "512", "--resume", "--env", "UavSpline-v0"]) == 2
    assert main([*common, "--timesteps", "512", "--resume", "--algo", "sac"]) == 2
    assert "trained with --algo ppo" in capsys.readouterr().err
    # Already there: nothing learned or rewritten, and the worker processes it started are
    # gone.
    before = {p: p.read_bytes() for p in (out / "model.zip", out / "config.json")}
    assert main([*common, "--n-envs", "2", "--vec-env", "subproc", "--timesteps", "128",
                 "--resume"]) == 0
    assert {p: p.read_bytes() for p in before} == before
    assert multiprocessing.active_children() == []


def test_evaluation_env_goes_through_its_bank():
    from training.callbacks import CycleBank

    env = CycleBank(gymnasium.make("UavSplinePlace-v0", bank_size=3, split="test"))
    names = []
    for _ in range(7):
        env.reset()
        names.append(env.unwrapped.entry.name)
    assert len(set(names[:3])) == 3 and names[3:6] == names[:3] and names[6] == names[0]


def test_vec_env_choice_reaches_training(tmp_path: Path):
    conf = _small_hyperparams(tmp_path, "ppo", "UavSplinePlace-v0", n_steps=64, batch_size=64,
                              n_epochs=1, env_kwargs={"bank_size": 2})
    out = tmp_path / "run"
    assert main(["train", "--n-envs", "2", "--vec-env", "dummy", "--timesteps", "128",
                 "--out", str(out), "--no-progress", "--eval-freq", "1000",
                 "--eval-episodes", "1", "--hyperparams", str(conf)]) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["vec_env"] == "dummy" and cfg["n_envs"] == 2


def test_training_bank_follows_the_split_in_env_kwargs(tmp_path: Path):
    from uav_spline_env.envs import scenario_source

    conf = _small_hyperparams(tmp_path, "ppo", "UavSplinePlace-v0", n_steps=64, batch_size=64,
                              n_epochs=1, env_kwargs={"bank_size": 2, "split": "train-mixed"})
    scenario_source._CACHE.clear()
    assert main(["train", "--n-envs", "2", "--vec-env", "dummy", "--timesteps", "128",
                 "--out", str(tmp_path / "run"), "--no-progress", "--eval-freq", "1000",
                 "--eval-episodes", "1", "--hyperparams", str(conf)]) == 0
    # The in-process envs prepared the split's two scenarios (and the test one it evaluates on).
    names = {key[0].name for key in scenario_source._CACHE}
    assert {"paper-like-1000", "mixed-100000"} <= names


def test_train_rejects_bad_input(tmp_path, capsys):
    assert main(["train", "--env", "Nope-v0", "--out", str(tmp_path)]) == 2
    assert "Nope-v0" in capsys.readouterr().err
    assert main(["train", "--algo", "dqn", "--out", str(tmp_path)]) == 2
    with pytest.raises(SystemExit) as exit_info:  # argparse: usage and the error, status 2
        main(["train", "--seed", "-1", "--out", str(tmp_path / "neg")])
    assert exit_info.value.code == 2 and "--seed: must be >= 0" in capsys.readouterr().err
    assert main(["train", "--resume", "--out", str(tmp_path / "empty")]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    assert not (tmp_path / "empty").exists()  # nothing created for a mistyped --out
    # A broken hyperparameter file: one line naming it, nothing created.
    for text, message in [("", "expected a mapping"),
                          ("UavSplinePlace-v0: {n_steps: 64, bogus_arg: 3}", "no bogus_arg"),
                          ("UavSplinePlace-v0: {policy_kwargs: 'dict(x=[1'}", "cannot parse"),
                          ("UavSplinePlace-v0: {env_kwargs: {split: trian-mixed}}",
                           "env_kwargs.split: 'trian-mixed' is not a training split"),
                          ("UavSplinePlace-v0: {env_kwargs: {split: test}}",
                           "env_kwargs.split: 'test' is not a training split"),
                          ("UavSplinePlace-v0: [1, 2", "cannot read hyperparameters"),
                          # Values SB3 takes unchecked and trips over inside learn().
                          ("UavSplinePlace-v0: {gamma: abc}", "gamma: expected a number"),
                          ("UavSplinePlace-v0: {n_epochs: 0}", "n_epochs: must be >= 1"),
                          ("UavSplinePlace-v0: {ent_coef: auto}", "ent_coef: expected a number"),
                          ("UavSplinePlace-v0: {normalize_advantage: 1}",
                           "normalize_advantage: expected true or false"),
                          ("UavSplinePlace-v0: {policy_kwargs: 'dict(net_arch=[-1])'}",
                           "net_arch must list layer sizes > 0"),
                          # The env's own checks, in this process (not in a worker).
                          ("UavSplinePlace-v0: {env_kwargs: {bank_size: -1}}",
                           "env_kwargs: bank_size must be an integer in"),
                          ("UavSplinePlace-v0: {env_kwargs: {alpha: -3}}", "env_kwargs: alpha"),
                          ("UavSplinePlace-v0: {env_kwargs: {foo: 1}}",
                           "unexpected keyword argument 'foo'")]:
        conf = tmp_path / "bad.yml"
        conf.write_text(text)
        assert main(["train", "--hyperparams", str(conf), "--out", str(tmp_path / "hp")]) == 2
        err = capsys.readouterr().err
        assert message in err and str(conf) in err and len(err.splitlines()) == 1
        assert not (tmp_path / "hp").exists()


@pytest.mark.parametrize("env_id", ["UavSplinePlace-v0", "UavSpline-v0"])
def test_sac_policy_trains_and_evaluates(tmp_path: Path, env_id, capsys):
    from agents.learned import load_policy

    conf = _small_hyperparams(tmp_path, "sac", env_id, learning_starts=32, batch_size=32,
                              buffer_size=1000, env_kwargs={"bank_size": 2})
    out = tmp_path / "run"
    assert main(["train", "--algo", "sac", "--env", env_id, "--n-envs", "1",
                 "--timesteps", "64", "--out", str(out), "--no-progress", "--eval-freq", "1000",
                 "--eval-episodes", "1", "--hyperparams", str(conf)]) == 0
    policy = load_policy(str(out))
    assert policy.algo == "sac" and policy.env_id == env_id
    if env_id == "UavSplinePlace-v0":
        # A resume restores the replay buffer (only the newest checkpoint keeps one).
        from stable_baselines3.common.save_util import load_from_pkl

        assert main(["train", "--algo", "sac", "--env", env_id, "--n-envs", "1",
                     "--timesteps", "96", "--out", str(out), "--no-progress", "--eval-freq",
                     "1000", "--eval-episodes", "1", "--hyperparams", str(conf),
                     "--resume"]) == 0
        buffers = list((out / "checkpoints").glob("model_replay_buffer_*_steps.pkl"))
        assert [b.name for b in buffers] == ["model_replay_buffer_96_steps.pkl"]
        assert load_from_pkl(buffers[0]).size() == 96
    capsys.readouterr()
    args = ["evaluate", "--model", str(out), "--scenarios", "test", "--n", "2"]
    def scenario_and_j():
        assert main(args) == 0
        lines = capsys.readouterr().out.splitlines()
        assert lines[-1].startswith("2 scenarios")
        return [tuple(line.split()[:2]) for line in lines[1:-1]]

    first = scenario_and_j()
    assert len(first) == 2 and first == scenario_and_j()  # deterministic
    # The deterministic action is the squashed mean, inside the action space.
    obs = np.zeros(int(np.prod(policy.model.observation_space.shape)), dtype=np.float32)
    action = policy.deterministic_action(obs)
    assert np.all(np.abs(action) <= 1.0)


@pytest.mark.parametrize("to_group", [True, False], ids=["sigint-to-group", "sigterm-to-trainer"])
def test_a_stopped_run_saves_a_checkpoint_and_exits_cleanly(tmp_path: Path, to_group):
    """Ctrl-C reaches the trainer and its SubprocVecEnv workers; SIGTERM (a scheduler) the
    trainer alone. Either way: a checkpoint, exit 130, and no worker left behind."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "training.cli", "train", "--algo", "ppo", "--env",
           "UavSplinePlace-v0", "--timesteps", "1000000", "--n-envs", "2", "--no-progress",
           "--checkpoint-freq", "100000000", "--out", str(out)]
    # Default SIGINT in the child, whatever this test process inherited (see test_compare).
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.monotonic()
    while not list(out.glob("tb/*/events*")) and time.monotonic() < t0 + 120:
        time.sleep(0.1)  # TensorBoard's file appears when learn() starts
    time.sleep(1.0)
    if to_group:
        os.killpg(proc.pid, signal.SIGINT)
    else:
        os.kill(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-600:]
    assert "Traceback" not in err and "internal error" not in err, err[-600:]
    deadline = time.monotonic() + 15  # the workers (and multiprocessing's helpers) go too
    while time.monotonic() < deadline:
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        pytest.fail("processes of the run outlived it")
    ckpt = sorted(out.glob("checkpoints/model_*_steps.zip"))
    assert ckpt and (out / "checkpoints" / ckpt[-1].name.replace(
        "model_", "model_vecnormalize_").replace(".zip", ".pkl")).exists()


def test_value_checks_take_what_sb3_and_rl_zoo3_take():
    from stable_baselines3 import PPO, SAC

    from training.train import _check_values

    # rl-zoo3 style: whole floats for counts, a train_freq pair, learned entropy, no KL target.
    sac = _check_values(SAC, {"train_freq": [1, "episode"], "learning_starts": 1e3,
                              "buffer_size": 1e6, "ent_coef": "auto_0.1", "gamma": 0.0,
                              "tau": 0.0, "use_sde": True, "gradient_steps": -1}, "x")
    assert sac["learning_starts"] == 1000 and type(sac["buffer_size"]) is int
    assert sac["train_freq"] == [1, "episode"]
    ppo = _check_values(PPO, {"max_grad_norm": float("inf"), "target_kl": None, "gamma": 1.0,
                              "policy_kwargs": {"net_arch": {"pi": [64], "vf": [64, 64]}}}, "x")
    assert ppo["max_grad_norm"] == float("inf")
    # SB3's older net_arch, [dict(pi=..., vf=...)], which it still takes (with a warning).
    _check_values(PPO, {"policy_kwargs": {"net_arch": [{"pi": [64], "vf": [64]}]}}, "x")
    for hp, message in [({"buffer_size": 2.5}, "x.buffer_size: expected an integer"),
                        ({"gamma": 1.5}, "x.gamma: must be >= 0 and <= 1"),
                        ({"ent_coef": "auto"}, "x.ent_coef: expected a number"),
                        ({"policy_kwargs": {"net_arch": [64, 0]}}, "net_arch must list layer"),
                        ({"policy_kwargs": {"net_arch": {"pi": [-1]}}}, "net_arch must list"),
                        ({"n_steps": 10**400}, "x.n_steps: must be below 2**63"),
                        ({"n_steps": 0}, "x.n_steps: must be >= 1"),
                        ({"batch_size": -1, "buffer_size": 10}, "x.batch_size: must be >= 1"),
                        ({"vf_coef": 10**400}, "x.vf_coef: expected a number")]:
        with pytest.raises(InputError, match=re.escape(message)):
            _check_values(SAC if "buffer_size" in hp else PPO, hp, "x")


def test_eval_episodes_beyond_the_test_split_exit_2(tmp_path, capsys):
    assert main(["train", "--eval-episodes", "2000", "--out", str(tmp_path / "r")]) == 2
    assert "--eval-episodes: at most 1000" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_resume_refuses_a_damaged_run_in_one_line(tmp_path: Path, capsys):
    conf = _small_hyperparams(tmp_path, "ppo", "UavSplinePlace-v0", n_steps=32, batch_size=32,
                              n_epochs=1, env_kwargs={"bank_size": 2})
    args = ["train", "--n-envs", "1", "--vec-env", "dummy", "--no-progress", "--eval-freq",
            "1000", "--eval-episodes", "1", "--hyperparams", str(conf)]
    good = tmp_path / "run"
    assert main([*args, "--timesteps", "32", "--out", str(good)]) == 0
    capsys.readouterr()
    steps = 32

    def damaged(name: str, damage) -> Path:
        out = tmp_path / name
        shutil.copytree(good, out)
        damage(out)
        return out

    cases = [
        (damaged("zip", lambda o: (o / "checkpoints" / f"model_{steps}_steps.zip").write_text(
            "junk")), "model_32_steps.zip: cannot load"),
        (damaged("pkl", lambda o: (o / "checkpoints" / f"model_vecnormalize_{steps}_steps.pkl")
                 .write_bytes(b"\x80junk")), "model_vecnormalize_32_steps.pkl: cannot load"),
        # Without its configuration the checks that it is the run asked for would be skipped.
        (damaged("cfg", lambda o: (o / "config.json").write_text("{bad")),
         "config.json: cannot read the run's configuration"),
        (damaged("cfglist", lambda o: (o / "config.json").write_text("[1]")),
         "config.json: expected a JSON object"),
    ]
    for out, message in cases:
        before = sorted(p.relative_to(out) for p in out.rglob("*"))
        assert main([*args, "--timesteps", "64", "--out", str(out), "--resume"]) == 2
        err = capsys.readouterr().err
        assert message in err and len(err.splitlines()) == 1, err
        assert sorted(p.relative_to(out) for p in out.rglob("*")) == before
