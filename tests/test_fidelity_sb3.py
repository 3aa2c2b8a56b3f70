"""bench/fidelity_sb3.py: the report's "differences left" are computed from both sides' settings, SB3's TD3 warm-up
matches ours, and `--fresh-seeds` reports a subset of the seeds alone."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch

BENCH = Path(__file__).resolve().parent.parent / "bench"


@pytest.fixture
def fid(monkeypatch):
    spec = importlib.util.spec_from_file_location("fidelity_sb3", BENCH / "fidelity_sb3.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setattr(module, "detectable_shift", lambda n, envs: 1.0)  # its own test: test_bench_scripts.py
    return module


def _curves(folder: Path, env: str, finals: dict[str, list[float]]) -> None:
    """One CSV per run: returns rising to ``finals[impl][seed]`` at step 10."""
    (folder / "curves").mkdir(parents=True, exist_ok=True)
    for impl, values in finals.items():
        for seed, final in enumerate(values):
            rows = [(impl, env, seed, step, final * step / 10) for step in (5, 10)]
            pd.DataFrame(rows, columns=["impl", "env", "seed", "step", "return"]).to_csv(
                folder / "curves" / f"{impl}-{env.replace(':', '-')}-s{seed}.csv", index=False)


def _differences(fid, folder: Path, *flags: str, env: str = "HalfCheetah-v5") -> list[str]:
    """The "differences left" bullets of the report `flags` write on two seeds of made-up curves."""
    _curves(folder, env, {"d2rl": [100.0, 110.0], "sb3": [105.0, 95.0]})
    assert fid.main([*flags, "--envs", env, "--seeds", "0-1", "--no-pack", "--steps", "10", "--eval-every", "5",
                     "--report-only", "--out", str(folder)]) == 0
    text = (folder / "README.md").read_text()
    section = text.split("Differences left between the two sides:")[1].split("Settings compared")[0]
    return [line[2:] for line in section.splitlines() if line.startswith("- ")]


def test_a_difference_is_a_setting_whose_two_values_differ(fid):
    differ, matched = fid.differences({"a": "1", "b": "2", "log-std clamp": "[-5, 2]", "ours only": "x"},
                                      {"a": "1", "b": "3", "log-std clamp": "[-20, 2]"})
    assert differ == ["b: ours 2, SB3 3", f"log-std clamp: ours [-5, 2], SB3 [-20, 2] ({fid.NOTES['log-std clamp']})"]
    assert matched == ["a"]


def test_sac_d2rl_lists_the_log_prob_correction_and_not_the_matched_xavier_init(fid, tmp_path):
    """Both sides of the D2RL-4 check use Xavier (d2rl.sb3's policy gets our init); the typed-in list said they
    differed and left out SB3's log(1 - tanh^2 + 1e-6) against our exact correction."""
    listed = _differences(fid, tmp_path, "--arch", "d2rl", "--depth", "4")
    assert not any(d.startswith("initialisation") for d in listed)
    assert any(d.startswith("tanh log-prob correction: ours exact") and "+ 1e-06" in d for d in listed)
    assert any(d.startswith("log-std clamp: ours [-5, 2], SB3 [-20, 2]") for d in listed)
    mlp = _differences(fid, tmp_path / "mlp")  # SB3's own MlpPolicy keeps nn.Linear's init
    assert "initialisation: ours Xavier-uniform weights and zero biases, SB3 PyTorch's nn.Linear default" in mlp


def test_td3_lists_the_warmup_noise_only_where_sb3_adds_it(fid, tmp_path):
    assert _differences(fid, tmp_path / "matched", "--algo", "td3") == ["none among the settings compared"]
    listed = _differences(fid, tmp_path / "stock", "--algo", "td3", "--sb3-warmup-noise")
    assert listed == ["exploration noise during the random start: ours none (uniform random actions as drawn), "
                      "SB3 Gaussian 0.1 x max action added, then clipped"]
    assert "--sb3-warmup-noise" in (tmp_path / "stock" / "README.md").read_text()  # the command that repeats it


def test_dm_control_lists_the_environment_code(fid, tmp_path):
    listed = _differences(fid, tmp_path, env="dmc:walker-walk")
    assert any(d.startswith("environment code: ours d2rl.envs.dmc") and "DMCGym" in d for d in listed)


def _warmup_action(model, learning_starts: int) -> tuple[np.ndarray, np.ndarray]:
    """The action SB3 stores for one warm-up step, and the uniform draw it started from."""
    model.action_space.seed(7)
    drawn = model.policy.scale_action(model.action_space.sample())
    model.action_space.seed(7)
    _, stored = model._sample_action(learning_starts, model.action_noise)
    return stored[0], drawn


@pytest.mark.parametrize("stock", [False, True])
def test_sb3s_td3_warmup_actions_carry_no_noise_unless_asked(fid, stock):
    """SB3's `_sample_action` adds `action_noise` to its uniform warm-up actions; ours (d2rl.train.choose_actions)
    and sfujim/TD3 do not. The bench's SB3 TD3 matches ours; `--sb3-warmup-noise` keeps SB3's own."""
    s = {"algo": "td3", "arch": "mlp", "depth": 2, "width": 8, "batch_size": 4, "start_steps": 5,
         "sb3_warmup_noise": stock}
    env = gym.make("Pendulum-v1")  # bounds [-2, 2]: SB3 stores actions scaled to [-1, 1]
    model = fid._sb3_model(env, 0, s)
    model.num_timesteps = 0
    stored, drawn = _warmup_action(model, learning_starts=5)
    assert np.allclose(stored, drawn) != stock
    model.num_timesteps, model._last_obs = 5, env.reset(seed=0)[0][None]  # after the warm-up: the policy plus noise
    policy_action = model.policy.scale_action(model.predict(model._last_obs, deterministic=True)[0])
    _, explored = model._sample_action(5, model.action_noise)
    assert not np.allclose(explored, policy_action)
    env.close()


def test_our_tanh_log_prob_is_exact_where_sb3s_epsilon_is_not():
    """The settings' "exact log(1 - tanh(u)^2)": at u = 8, where tanh saturates, our log-probability is the exact
    change of variables and SB3's epsilon form is off by more than one nat."""
    from d2rl.agents.common import GaussianActor

    actor = GaussianActor("mlp", 3, 1, 2, 8, 1)
    obs = torch.zeros(1, 1, 3)
    mean, log_std = actor.net(obs).chunk(2, dim=-1)
    log_std = log_std.clamp(actor.log_std_min, actor.log_std_max)
    noise = ((8.0 - mean) / log_std.exp()).detach()
    _, logp = actor.sample(obs, noise)
    gauss = (-0.5 * noise.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum().item()
    exact = gauss - 2 * (math.log(2) - 8.0 - math.log1p(math.exp(-16.0)))  # log(1 - tanh(8)^2), computed stably
    sb3 = gauss - math.log(1 - math.tanh(8.0) ** 2 + 1e-6)
    assert logp.item() == pytest.approx(exact, abs=1e-3) and abs(logp.item() - sb3) > 1.0


def test_fresh_seeds_get_the_table_and_verdict_of_a_report_on_them_alone(fid, tmp_path):
    """Seeds 3-5 added after a verdict on seeds 0-2: the report on 0-5 shows them alone, and those rows are the
    ones a report on --seeds 3-5 computes."""
    finals = {"d2rl": [100.0, 110.0, 120.0, 300.0, 310.0, 290.0], "sb3": [400.0, 410.0, 420.0, 305.0, 295.0, 300.0]}
    for env in ("Hopper-v5", "Walker2d-v5"):
        _curves(tmp_path, env, finals)
    common = ["--algo", "td3", "--envs", "Hopper-v5,Walker2d-v5", "--no-pack", "--steps", "10", "--eval-every", "5",
              "--report-only", "--out", str(tmp_path)]
    assert fid.main([*common, "--seeds", "3-5"]) == 0
    alone = (tmp_path / "README.md").read_text()
    assert fid.main([*common, "--seeds", "0-5", "--fresh-seeds", "3-5"]) == 0
    text = (tmp_path / "README.md").read_text()
    table = [ln for ln in alone.splitlines() if ln.startswith("| ") and "d2rl (mean" not in ln]
    fresh = text.split("Seeds 3-5 alone")[1].split("Differences left")[0]
    assert all(row in fresh for row in table) and "| Hopper-v5 | 300 ± 10 | 300 ± 5 | 3 |" in fresh
    assert "Verdict on both environments: ours is WORSE" in text
    assert "Verdict on both environments, seeds 3-5 alone: ours is not worse" in fresh
    assert "--seeds 0-5 --steps 10 --eval-every 5 --no-pack --fresh-seeds 3-5" in text
    with pytest.raises(SystemExit):
        fid.main([*common, "--seeds", "0-5", "--fresh-seeds", "4-7"])


def test_the_sb3_side_leaves_no_log_folder_behind(fid, tmp_path, monkeypatch):
    """SB3's default logger makes a /tmp/SB3-<date> folder at every `learn()`; the bench gives its models one that
    writes nowhere, so a run leaves the temporary directory as it found it."""
    import tempfile

    monkeypatch.delenv("SB3_LOGDIR", raising=False)  # as outside the test session (conftest sets it)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    s = {"algo": "sac", "steps": 40, "start_steps": 20, "eval_every": 40, "eval_episodes": 1, "width": 16,
         "batch_size": 8, "arch": "mlp", "depth": 2, "sb3_warmup_noise": False}
    env = gym.make("Pendulum-v1")
    try:
        fid._sb3_model(env, 0, s).learn(total_timesteps=40)
    finally:
        env.close()
    assert list(tmp_path.iterdir()) == []
