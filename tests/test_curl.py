"""CURL from pixels: crops, encoder, contrastive loss, frame-once replay, packed seeds, a smoke run.

Sizes are tiny (width 32, batch 8, few filters where the test allows) so the file runs in well under
a minute on two shared cores.
"""

from __future__ import annotations

import copy
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from d2rl import envs
from d2rl.agents.curl import CURL, PixelEncoder
from d2rl.augment import center_crop, crop_at, member_generators, random_crop
from d2rl.config import RunConfig
from d2rl.replay_pixels import FrameReplay

OBS = (9, 100, 100)


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """One intra-op thread: on a shared 2-core machine OpenMP spinning makes 2 threads several times slower."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def curl_cfg(seeds=(0,), **hp) -> RunConfig:
    hp = {"batch_size": 8, "start_steps": 100, **hp}
    return RunConfig(algo="curl", obs="pixels", env="dmc:cartpole-swingup", policy_arch="d2rl", policy_depth=4,
                     q_arch="d2rl", q_depth=4, policy_width=32, q_width=32, seeds=tuple(seeds),
                     hp=tuple(sorted(hp.items())))


def random_batch(gen: torch.Generator, k: int, b: int, act_dim: int = 1) -> dict[str, torch.Tensor]:
    img = lambda: torch.randint(0, 256, (k, b, *OBS), dtype=torch.uint8, generator=gen)
    return {"obs": img(), "next_obs": img(), "act": torch.rand(k, b, act_dim, generator=gen) * 2 - 1,
            "rew": torch.rand(k, b, generator=gen), "done": torch.zeros(k, b)}


# ---- crops ---------------------------------------------------------------------------------------
def test_crops_shapes_dtype_and_content():
    x = torch.randint(0, 256, (2, 5, *OBS), dtype=torch.uint8)
    c = center_crop(x, 84)
    assert c.shape == (2, 5, 9, 84, 84) and c.dtype == torch.uint8
    assert torch.equal(c, x[..., 8:92, 8:92])

    r = random_crop(x, 84, member_generators([0, 1], salt=11))
    assert r.shape == (2, 5, 9, 84, 84) and r.dtype == torch.uint8
    # the same generators give the same offsets; every crop is a window of its own image
    g = member_generators([0, 1], salt=11)
    for k in range(2):
        top, left = torch.randint(0, 16, (5,), generator=g[k]), torch.randint(0, 16, (5,), generator=g[k])
        for n in range(5):
            t, s = int(top[n]), int(left[n])
            assert torch.equal(r[k, n], x[k, n, :, t : t + 84, s : s + 84])
    assert torch.equal(crop_at(x[0], torch.zeros(5, dtype=torch.long), torch.full((5,), 3), 84),
                       x[0, :, :, 0:84, 3:87])


def test_pixel_env_stack_shape():
    env = envs.make("dmc:cartpole-swingup", seed=0, obs="pixels")
    obs, _ = env.reset()
    assert obs.shape == OBS and obs.dtype == np.uint8
    assert np.array_equal(obs[:3], obs[6:])  # a reset stack repeats the first frame
    nxt, *_ = env.step(env.action_space.sample())
    assert np.array_equal(nxt[:6], obs[3:])  # newest frame last: the stack shifts by one frame
    env.close()


def test_headless_rendering_needs_no_user_setting():
    """The project picks MUJOCO_GL=egl itself: a fresh interpreter without it renders a pixel stack."""
    code = ("import os; from d2rl import envs; e = envs.make('dmc:cartpole-swingup', 0, obs='pixels'); "
            "o, _ = e.reset(); print(os.environ['MUJOCO_GL'], o.shape, o.dtype, int(o.max()) > 0)")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[0].strip() == "egl (9, 100, 100) uint8 True"


# ---- encoder and contrastive loss ------------------------------------------------------------------
def test_encoder_output_shape():
    enc = PixelEncoder(9, 84, latent=50, layers=4, filters=32, members=2, tanh=False)
    assert enc.out_dim == 32 * 35 * 35  # CURL's OUT_DIM[4] = 35 for 84x84 inputs
    x = enc.prepare(torch.randint(0, 256, (2, 3, 9, 84, 84), dtype=torch.uint8))
    assert enc.conv(x).shape == (2, 3, enc.out_dim)
    z = enc(x)
    assert z.shape == (2, 3, 50) and torch.isfinite(z).all()


def test_contrastive_loss_falls_on_a_fixed_batch():
    """Smooth random images (upsampled 10x10 noise): two crops of one image share most of their content."""
    gen = torch.Generator().manual_seed(0)
    agent = CURL(curl_cfg(conv_filters=8), OBS, act_dim=1)
    batch = random_batch(gen, 1, 16)
    coarse = torch.rand(16, 9, 10, 10, generator=gen)
    batch["obs"] = (torch.nn.functional.interpolate(coarse, size=100, mode="bilinear") * 255).to(torch.uint8)[None]
    losses = [float(agent.update(batch)["loss/curl"][0]) for _ in range(20)]
    assert np.mean(losses[-5:]) < 0.5 * np.mean(losses[:5]), losses


# ---- frame-once replay -----------------------------------------------------------------------------
def _fill_from_env(replay: FrameReplay, steps: int) -> tuple[list[np.ndarray], list[np.ndarray], list[bool]]:
    """Step a pixel env as d2rl.train does (reset at episode end, first flags) and record every transition."""
    env = envs.make("dmc:cartpole-swingup", seed=0, obs="pixels")
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    first, rec_obs, rec_next, rec_first = True, [], [], []
    for _ in range(steps):
        o, r, term, trunc, _ = env.step(rng.uniform(-1, 1, 1).astype(np.float32))
        replay.add(torch.as_tensor(obs[None]), torch.zeros(1, 1), torch.tensor([r]), torch.as_tensor(o[None]),
                   torch.tensor([float(term)]), first=np.array([first]))
        rec_obs.append(obs), rec_next.append(o), rec_first.append(first)
        first = term or trunc
        obs = env.reset()[0] if first else o
    env.close()
    return rec_obs, rec_next, rec_first


def test_frame_replay_round_trip_across_episode_boundary():
    steps = 140  # cartpole-swingup pixels: 1000 / action repeat 8 = 125 steps per episode
    replay = FrameReplay(1, 200, OBS, 1, [0])
    rec_obs, rec_next, rec_first = _fill_from_env(replay, steps)
    assert sum(rec_first) == 2 and replay.size == steps
    assert int(replay.n_frames[0]) == steps + 2  # one frame per step, plus each reset frame once

    got = replay.gather(torch.arange(steps)[None])
    assert got["obs"].dtype == torch.uint8 and got["obs"].shape == (1, steps, *OBS)
    for t in range(steps):
        assert np.array_equal(got["obs"][0, t].numpy(), rec_obs[t]), t

    idx = copy.deepcopy(replay.rngs[0]).integers(0, replay.size, size=64)  # what sample() will draw
    b = replay.sample(64)
    assert b["obs"].shape == b["next_obs"].shape == (1, 64, *OBS)
    for j, t in enumerate(idx):
        assert np.array_equal(b["obs"][0, j].numpy(), rec_obs[t])
        assert np.array_equal(b["next_obs"][0, j].numpy(), rec_next[t])  # the pre-reset frame at the boundary


def test_frame_replay_drops_transitions_whose_frames_are_gone():
    """Episodes of one step with distinct start frames use 4 frames per transition: the frame ring
    overflows, and the buffer must shrink its window rather than return overwritten frames."""
    rb = FrameReplay(2, 10, OBS, 1, [0, 1])
    frame_no = [0]

    def stack():
        frames = []
        for _ in range(3):
            frame_no[0] += 1
            frames.append(torch.full((3, *OBS[1:]), frame_no[0] % 251, dtype=torch.uint8))
        return torch.cat(frames)

    records = []
    for _ in range(30):
        obs, nxt = torch.stack([stack(), stack()]), torch.stack([stack(), stack()])
        rb.add(obs, torch.zeros(2, 1), torch.zeros(2), nxt, torch.zeros(2), first=np.array([True, True]))
        records.append((obs, nxt))
    assert 0 < rb.size < 10
    n = rb.size
    got = rb.gather(torch.arange(n).repeat(2, 1))
    for j in range(n):
        obs, _ = records[len(records) - n + j]
        assert torch.equal(got["obs"][:, j], obs)


def test_frame_replay_bytes_and_checkpoint(tmp_path):
    rb = FrameReplay(1, 1000, OBS, 1, [0])
    frame = 3 * 100 * 100
    assert rb.frames.dtype == torch.uint8
    assert rb.nbytes() / rb.capacity < 1.15 * frame  # about one frame per transition, not 2 x 9 channels
    rec_obs, _, _ = _fill_from_env(rb, 30)
    torch.save(rb.state_dict(), tmp_path / "rb.pt")
    rb2 = FrameReplay(1, 1000, OBS, 1, [0])
    rb2.load_state_dict(torch.load(tmp_path / "rb.pt", weights_only=True))
    assert torch.equal(rb2.gather(torch.arange(30)[None])["obs"], rb.gather(torch.arange(30)[None])["obs"])
    assert torch.equal(rb2.sample(8)["next_obs"], rb.sample(8)["next_obs"])


# ---- packed seeds ----------------------------------------------------------------------------------
@pytest.mark.parametrize("init", ["default", "orthogonal"])
def test_packed_update_equals_single_member_updates(init):
    hp = {"conv_filters": 8, "init": init}
    packed = CURL(curl_cfg((0, 1), **hp), OBS, act_dim=2)
    singles = [CURL(curl_cfg((s,), **hp), OBS, act_dim=2) for s in (0, 1)]
    for name, mod in packed.modules().items():  # initialisation: member k starts as seed k alone
        for k, single in enumerate(singles):
            for p_name, p in mod.state_dict().items():
                q = single.modules()[name].state_dict()[p_name]
                torch.testing.assert_close(p[k * q.shape[0] : (k + 1) * q.shape[0]], q, atol=0, rtol=0)

    gen = torch.Generator().manual_seed(3)
    batches = [random_batch(gen, 1, 8, act_dim=2) for _ in range(2)]
    packed_batch = {n: torch.cat([b[n] for b in batches]) for n in batches[0]}
    out = packed.update(packed_batch)
    outs = [a.update(b) for a, b in zip(singles, batches)]
    for name in ("loss/q", "loss/policy", "loss/curl"):
        torch.testing.assert_close(out[name], torch.cat([o[name] for o in outs]), atol=1e-5, rtol=1e-5)
    # A packed bmm rounds member k's gradients differently from one member's (~1e-8); Adam's first step
    # (about lr * sign(g)) can turn that into up to lr where a gradient is near zero: a few such elements.
    for name, mod in packed.modules().items():
        for p_name, p in mod.state_dict().items():
            for k, single in enumerate(singles):
                q = single.modules()[name].state_dict()[p_name]
                diff = (p[k * q.shape[0] : (k + 1) * q.shape[0]] - q).abs()
                assert float(diff.max()) <= packed.hp.lr_q, f"{name}.{p_name}"
                assert float((diff > 1e-5).float().mean()) < 0.01, f"{name}.{p_name}"
    obs = torch.randint(0, 256, (2, *OBS), dtype=torch.uint8)
    torch.testing.assert_close(packed.act(obs, explore=False),
                               torch.cat([a.act(obs[k : k + 1], explore=False) for k, a in enumerate(singles)]),
                               atol=1e-5, rtol=0)


def test_agent_state_dict_round_trip(tmp_path):
    cfg = curl_cfg(conv_filters=8)
    agent = CURL(cfg, OBS, act_dim=1)
    agent.update(random_batch(torch.Generator().manual_seed(0), 1, 8))
    torch.save(agent.state_dict(), tmp_path / "agent.pt")
    other = CURL(cfg.replace(seeds=(5,)), OBS, act_dim=1)
    other.load_state_dict(torch.load(tmp_path / "agent.pt", weights_only=True))
    batch = random_batch(torch.Generator().manual_seed(1), 1, 8)
    torch.testing.assert_close(other.update(batch), agent.update(batch), atol=0, rtol=0)
    ranks = agent.srank_metrics(batch["obs"], batch["act"])
    assert set(ranks) == {"srank/policy_features", "srank/policy_weights", "srank/q_features", "srank/q_weights"}


# ---- end to end ------------------------------------------------------------------------------------
def test_curl_d2rl_smoke_run(tmp_path):
    from d2rl.tracking import MemorySink
    from d2rl.train import train

    # the brief's tiny budget; 8 conv filters instead of 32 keep it to seconds on a shared CPU
    cfg = curl_cfg(conv_filters=8, start_steps=10).replace(steps=400, eval_every=200, eval_episodes=1,
                                                           srank_samples=64)
    sink = MemorySink()
    out = train(cfg, sink, ckpt_dir=tmp_path, progress=False)
    assert out[0]["status"] == "FINISHED" and np.isfinite(out[0]["final_return"])
    assert (tmp_path / "checkpoint.pt").exists()
    logged = {name for rows in sink.metrics.values() for name, _, _ in rows}
    assert {"eval/return", "loss/curl", "loss/q", "loss/policy", "srank/q_features"} <= logged
    # budgets count env steps: 400 steps at repeat 8 are 50 decisions, updates after 10 decisions
    assert sink.params["env.env_action_repeat"] == 8 and [s for s, _ in sink.curve(0)] == [200, 400]
    assert sink.params["env.env_render_quality"] == "fast"  # the render quality is recorded in every run
    assert sink.status[0][0] == "FINISHED"


def test_curl_start_counts_agent_decisions(monkeypatch):
    """CURL's init_steps counts agent decisions (train.py steps once per decision): with action repeat 8,
    5 start decisions are 40 environment steps of random actions, and updates begin after them."""
    from d2rl import agents
    from d2rl.agents.sac import SACParams
    from d2rl.tracking import MemorySink
    from d2rl.train import train

    assert CURL.Params.start_unit == "decisions" and CURL.Params().start_steps == 1000
    assert agents.start_env_steps(CURL.Params(start_steps=5), 8) == 40
    assert agents.start_env_steps(SACParams(start_steps=5), 8) == 5  # the others count environment steps
    acted, updated = [], []
    act, update = CURL.act, CURL.update
    monkeypatch.setattr(CURL, "act", lambda self, obs, explore: (acted.append(explore), act(self, obs, explore))[1])
    monkeypatch.setattr(CURL, "update", lambda self, b: (updated.append(1), update(self, b))[1])
    cfg = curl_cfg(conv_filters=4, start_steps=5, batch_size=4).replace(steps=80, eval_every=80, eval_episodes=1,
                                                                        srank_samples=8)
    train(cfg, MemorySink(), progress=False)
    # 10 decisions: 5 random, then 5 by the policy; an update after each of those 5
    assert acted.count(True) == 5 and len(updated) == 5
