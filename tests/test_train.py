"""Training loop: reproducible curves, checkpoints that resume, numerical faults, learning."""

import math

import numpy as np
import pytest
import torch

from d2rl import identity
from d2rl.config import RunConfig
from d2rl.tracking import MemorySink, MLflowSink
from d2rl.train import PHASES, load_checkpoint, train

TINY = RunConfig(algo="sac", env="gym:Pendulum-v1", policy_arch="d2rl", policy_depth=2, q_arch="d2rl", q_depth=2,
                 policy_width=16, q_width=16, seeds=(0, 1), steps=600, eval_every=200, eval_episodes=1,
                 hp=(("batch_size", 32), ("start_steps", 200)))


def curves(sink: MemorySink, name: str = "eval/return"):
    return [sink.curve(k, name) for k in sorted(sink.metrics)]


@pytest.mark.parametrize("algo", ["sac", "td3", "ddpg"])
def test_same_seed_same_curve(algo, tmp_path):
    cfg = TINY.replace(algo=algo)
    a, b = MemorySink(), MemorySink()
    train(cfg, a, ckpt_dir=tmp_path / "a", progress=False)
    train(cfg, b, ckpt_dir=tmp_path / "b", progress=False)
    assert curves(a) == curves(b)
    assert curves(a, "loss/q") == curves(b, "loss/q")
    assert [s for s, _ in curves(a)[0]] == [200, 400, 600]
    assert curves(a)[0] != curves(a)[1]  # seeds differ


def test_packed_member_matches_single_run(tmp_path):
    """Seed 1 packed with seed 0 starts, explores and samples as seed 1 alone (float tolerance)."""
    packed, single = MemorySink(), MemorySink()
    train(TINY, packed, ckpt_dir=tmp_path / "p", progress=False)
    train(TINY.replace(seeds=(1,)), single, ckpt_dir=tmp_path / "s", progress=False)
    p = packed.curve(1, "loss/q")
    s = single.curve(0, "loss/q")
    assert [x for x, _ in p] == [x for x, _ in s]
    np.testing.assert_allclose([v for _, v in p], [v for _, v in s], rtol=1e-3)


def test_metrics_and_tags(tmp_path):
    sink = MemorySink()
    out = train(TINY, sink, ckpt_dir=tmp_path, progress=False, tags={"artifact": "x"})
    names = {n for n, _, _ in sink.metrics[0]}
    for n in ("eval/return", "eval/return_std", "train/episode_return", "loss/q", "loss/policy", "loss/alpha",
              "alpha", "perf/sps", "srank/q_features", "srank/q_weights", "srank/policy_features",
              "srank/policy_weights", "train/episode_length", "perf/time_total",
              *(f"perf/time_{phase}" for phase in PHASES)):
        assert n in names, n
    assert sink.tags[1]["seed"] == "1" and sink.tags[0]["artifact"] == "x"
    assert sink.tags[0]["config_hash"] == identity.member_hash(TINY, 0) != identity.member_hash(TINY, 1)
    assert [o["status"] for o in out] == ["FINISHED", "FINISHED"]
    assert sink.artifacts[0] == ["weights.safetensors", "config.json"]
    assert sink.params["hp.batch_size"] == 32 and sink.params["cfg.algo"] == "sac"
    ck = load_checkpoint(tmp_path / "checkpoint.pt")  # weights_only=True
    assert ck["step"] == 600 and ck["replay"]["size"] == 600


def test_nan_fails_one_member_and_the_other_finishes(tmp_path, monkeypatch):
    from d2rl.agents.sac import SAC

    orig = SAC.update

    def poisoned(self, b):
        out = orig(self, b)
        out["loss/q"] = out["loss/q"].clone()
        out["loss/q"][1] = float("nan")
        return out

    monkeypatch.setattr(SAC, "update", poisoned)
    sink = MemorySink()
    out = train(TINY, sink, ckpt_dir=tmp_path, progress=False)
    assert out[0]["status"] == "FINISHED"
    assert out[1]["status"] == "FAILED" and "non-finite loss/q" in out[1]["reason"]
    assert sink.status[1][0] == "FAILED"


def test_a_run_logs_its_initial_weight_srank_at_step_0(tmp_path):
    """Before any update each member logs the srank of its untrained weights at step 0 (its features need data,
    so not theirs): the srank of the penultimate weight block of a freshly built agent at the same seed."""
    from d2rl.srank import srank_of
    from d2rl.train import build

    sink = MemorySink()
    train(TINY, sink, progress=False)
    fresh = build(TINY).agent
    for k in range(len(TINY.seeds)):
        at0 = {n: v for n, v, s in sink.metrics[k] if s == 0 and n.startswith("srank/")}
        assert at0 == {"srank/policy_weights": srank_of(fresh.actor.net.hidden_weight(k)),
                       "srank/q_weights": srank_of(fresh.q.net.hidden_weight(k * fresh.q.n))}, k
        assert 0 < at0["srank/q_weights"] <= TINY.q_width
    trained = [v for n, v, s in sink.metrics[0] if n == "srank/q_weights" and s == TINY.steps]
    assert len(trained) == 1  # the trained net's, to read against the step-0 one


def test_resume_continues_the_same_runs_without_gaps(tmp_path, tmp_uri):
    """A crash after the checkpoint at 400 steps: resuming continues at 400 into the same MLflow runs."""
    cfg = TINY.replace(steps=800)
    ckpt = tmp_path / "ck"

    class Crash(Exception):
        pass

    class CrashingSink(MLflowSink):
        def log(self, member, metrics, step):
            if step > 500:
                raise Crash("simulated crash")
            super().log(member, metrics, step)

    with pytest.raises(Crash):
        train(cfg, CrashingSink(tmp_uri, "t"), ckpt_dir=ckpt, progress=False)
    assert load_checkpoint(ckpt / "checkpoint.pt")["step"] == 400
    sink = MLflowSink(tmp_uri, "t")
    out = train(cfg, sink, ckpt_dir=ckpt, progress=False)
    first_ids = load_checkpoint(ckpt / "checkpoint.pt")["run_ids"]
    assert [o["run_id"] for o in out] == first_ids
    for rid in first_ids:
        steps = [m.step for m in sink.client.get_metric_history(rid, "eval/return")]
        assert steps == [200, 400, 600, 800]
        assert [m.step for m in sink.client.get_metric_history(rid, "srank/q_weights")] == [0, 200, 400, 600, 800]
        assert sink.client.get_run(rid).info.status == "FINISHED"
    runs = sink.client.search_runs([sink.experiment_id()])
    assert len(runs) == 2


def test_resume_restores_the_srank_sampling_stream(tmp_path, monkeypatch):
    """After a crash and resume, the srank batch at 600 is drawn from the same stream state as without the crash."""
    import d2rl.train as T

    draws: list[list] = []
    orig = T.srank_batch

    def recording(agent, replay, n, rngs):
        draws.append([r.bit_generator.state["state"]["state"] for r in rngs])
        return orig(agent, replay, n, rngs)

    monkeypatch.setattr(T, "srank_batch", recording)
    cfg = TINY.replace(steps=800)
    train(cfg, MemorySink(), ckpt_dir=tmp_path / "whole", progress=False)
    whole, draws[:] = list(draws), []

    class CrashingSink(MemorySink):
        def log(self, member, metrics, step):
            if step > 500:
                raise RuntimeError("simulated crash")
            super().log(member, metrics, step)

    with pytest.raises(RuntimeError, match="simulated crash"):
        train(cfg, CrashingSink(), ckpt_dir=tmp_path / "ck", progress=False)
    assert load_checkpoint(tmp_path / "ck" / "checkpoint.pt")["step"] == 400 and len(draws) == 2
    draws[:] = []
    train(cfg, MemorySink(), ckpt_dir=tmp_path / "ck", progress=False)
    assert len(whole) == 4 and len(draws) == 2  # evaluations at 200, 400, 600, 800; resumed: 600, 800
    assert draws[0] == whole[2]


@pytest.mark.parametrize("repeat,ends", [(4, [200, 400]), (3, [201, 402])])
def test_episode_metrics_count_environment_steps(tmp_path, repeat, ends):
    """Pendulum's episodes last 200 environment steps whatever the repeat, and are logged at the step reached
    (repeat 3: the 67th decision ends the episode after 2 of its 3 steps, at step 201 of the budget's clock)."""
    cfg = TINY.replace(seeds=(0,), steps=402 if repeat == 3 else 400, eval_every=200, action_repeat=repeat)
    sink = MemorySink()
    train(cfg, sink, ckpt_dir=tmp_path, progress=False)
    assert [s for s, _ in sink.curve(0, "train/episode_return")] == ends
    assert sink.curve(0, "train/episode_length") == [(s, 200.0) for s in ends]


@pytest.mark.parametrize("quality,shadows", [("fast", False), ("paper", True)])
def test_render_quality_reaches_the_envs_and_the_params(quality, shadows):
    """The run's render_quality builds its training and evaluation envs and is recorded in the run params."""
    from d2rl.train import build, run_params

    cfg = RunConfig(algo="curl", obs="pixels", env="dmc:cartpole-swingup", policy_width=16, q_width=16, seeds=(0,),
                    steps=200, eval_every=200, eval_episodes=1, render_quality=quality,
                    hp=(("batch_size", 8), ("conv_filters", 8)))
    m = build(cfg)
    for env in (m.train_envs[0], m.eval_envs[0][0]):
        assert (env.unwrapped._physics.model.vis.quality.shadowsize > 0) == shadows
    assert run_params(m)["env.env_render_quality"] == quality
    assert run_params(m)["cfg.render_quality"] == quality


def test_render_quality_is_part_of_a_pixel_runs_identity_only():
    pixels = RunConfig(algo="curl", obs="pixels", env="dmc:cartpole-swingup")
    assert identity.member_hash(pixels, 0) != identity.member_hash(pixels.replace(render_quality="paper"), 0)
    assert identity.member_hash(TINY, 0) == identity.member_hash(TINY.replace(render_quality="paper"), 0)


def test_bad_render_quality_is_refused():
    from d2rl.config import ConfigError
    from d2rl.validate import validate

    with pytest.raises(ConfigError, match="unknown render_quality 'ultra'; valid choices: fast, paper"):
        validate(TINY.replace(render_quality="ultra"))


def test_dmc_states_smoke(tmp_path):
    cfg = TINY.replace(env="dmc:cartpole-swingup", steps=400, seeds=(0,), eval_every=400)
    sink = MemorySink()
    out = train(cfg, sink, ckpt_dir=tmp_path, progress=False)
    assert out[0]["status"] == "FINISHED" and math.isfinite(out[0]["final_return"])
    assert sink.params["env.env_family"] == "dmc"


@pytest.mark.slow
@pytest.mark.parametrize("algo,precision,steps", [("sac", "fp32", 6_000),
                                                  pytest.param("td3", "fp32", 10_000, marks=pytest.mark.veryslow),
                                                  pytest.param("sac", "bf16", 10_000, marks=pytest.mark.veryslow)])
def test_learns_pendulum(algo, precision, steps, tmp_path):
    """D2RL-4 beats a random policy (about -1200) by a clear margin: mean eval return > -400. SAC seed 0 on this
    machine class: -1092, -277, -236, -138, -100 at 2k, 4k, ... 10k steps, so the default run stops at 6k."""
    cfg = RunConfig(algo=algo, env="gym:Pendulum-v1", policy_arch="d2rl", policy_depth=4, q_arch="d2rl",
                    q_depth=4, policy_width=64, q_width=64, seeds=(0,), steps=steps, eval_every=2_000,
                    eval_episodes=10, hp=(("precision", precision), ("start_steps", 1000)))
    sink = MemorySink()
    out = train(cfg, sink, ckpt_dir=tmp_path, progress=False)
    curve = sink.curve(0)
    print(f"{algo} ({precision}) Pendulum-v1 d2rl-4 width 64, eval curve: {curve}")
    assert out[0]["final_return"] > -400, curve


def test_steps_count_environment_steps_after_action_repeat(tmp_path):
    """With action repeat 4 a 400-step budget is 100 agent decisions; evaluations land on the schedule."""
    cfg = TINY.replace(seeds=(0,), steps=400, eval_every=200, action_repeat=4, hp=(("batch_size", 16),
                                                                                 ("start_steps", 200)))
    sink = MemorySink()
    train(cfg, sink, ckpt_dir=tmp_path, progress=False)
    assert [s for s, _ in sink.curve(0, "eval/return")] == [200, 400]
    ck = load_checkpoint(tmp_path / "checkpoint.pt")
    assert ck["step"] == 400 and ck["replay"]["size"] == 100
    assert sink.params["env.env_action_repeat"] == 4


class _CountingEnv:
    """Episodes of fixed length whose return is the episode's index: shows which episodes ran."""

    def __init__(self, length: int):
        self.length, self.t, self.episode = length, 0, -1

    def reset(self, seed=None):
        self.t, self.episode = 0, self.episode + 1
        return np.zeros(3, np.float32), {}

    def step(self, action):
        self.t += 1
        r = float(self.episode) if self.t == 1 else 0.0
        return np.zeros(3, np.float32), r, False, self.t >= self.length, {}


class _Policy:
    def __init__(self):
        self.shapes = []

    def act(self, obs, explore):
        self.shapes.append(tuple(obs.shape))
        return torch.zeros(*obs.shape[:-1], 1)


@pytest.mark.parametrize("parallel,episodes", [(1, 3), (3, 3), (3, 5)])
def test_evaluate_runs_each_episode_once_side_by_side(parallel, episodes):
    from d2rl.train import evaluate

    envs_ = [[_CountingEnv(4) for _ in range(parallel)] for _ in range(2)]
    pol = _Policy()
    mean, sd, success = evaluate(pol, envs_, episodes, torch.device("cpu"))
    assert np.isnan(success).all()  # these envs report no is_success
    quota = [episodes // parallel + (e < episodes % parallel) for e in range(parallel)]
    expected = np.mean([i for q in quota for i in range(q)])
    np.testing.assert_allclose(mean, [expected, expected])
    assert len(pol.shapes) == 4 * max(quota)  # one batched call per step for all members and envs
    assert pol.shapes[0] == ((2, 3) if parallel == 1 else (2, parallel, 3))
    assert [[e.episode for e in row] for row in envs_][0] == [q - 1 for q in quota]  # no reset after the last


def test_each_episodes_rwrl_perturbation_is_logged():
    """The physics value an RWRL env draws at every episode start is a metric at the step the episode starts."""
    cfg = RunConfig(algo="td3", env="rwrl:cartpole-swingup-easy", seeds=(0,), steps=2000, eval_every=2000,
                    eval_episodes=1, policy_width=16, q_width=16).replace(hp={"start_steps": 2000})
    sink = MemorySink()
    train(cfg, sink, progress=False)
    drawn = sink.curve(0, "rwrl/pole_length")
    assert [s for s, _ in drawn] == [0, 1000, 2000]
    assert len({v for _, v in drawn}) == 3 and all(v > 0 for _, v in drawn)
    assert [s for s, _ in sink.curve(0, "rwrl/pole_mass")] == [0, 1000, 2000]
