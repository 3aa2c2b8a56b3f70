"""Our TD3 against Stable-Baselines3 piece by piece: the update on the same weights and batches, the exploring action
on the same noise, the loop on the same actions."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from d2rl.agents.td3 import TD3
from d2rl.config import RunConfig

sb3 = pytest.importorskip("stable_baselines3")

OBS, ACT, WIDTH, BATCH = 3, 1, 32, 64


def _sb3_linears(seq: torch.nn.Module) -> list[torch.nn.Linear]:
    return [m for m in seq if isinstance(m, torch.nn.Linear)]


def _ours_linears(trunk, member: int) -> list[tuple[torch.Tensor, torch.Tensor]]:
    layers = list(trunk.layers) + [trunk.head]
    return [(layer.weight[member].T, layer.bias[member, 0]) for layer in layers]


@torch.no_grad()
def _copy(ours, member: int, theirs: torch.nn.Module) -> None:
    for (w, b), lin in zip(_ours_linears(ours, member), _sb3_linears(theirs), strict=True):
        lin.weight.copy_(w)
        lin.bias.copy_(b)


def _gap(ours, member: int, theirs: torch.nn.Module) -> float:
    return max(max((w - lin.weight).abs().max().item(), (b - lin.bias).abs().max().item())
               for (w, b), lin in zip(_ours_linears(ours, member), _sb3_linears(theirs), strict=True))


def test_td3_update_matches_sb3_train_on_the_same_weights_and_batches():
    """Target smoothing, critic and actor losses, the policy delay, both targets and Adam: after 6 updates (3 actor
    steps) every weight agrees with SB3's to float rounding. Both sides get the same smoothing noise: SB3 draws it
    from torch's global generator, seeded before each update, and ours is handed the same draw in its units."""
    from stable_baselines3 import TD3 as SB3TD3
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.type_aliases import ReplayBufferSamples

    torch.manual_seed(0)
    ours = TD3(RunConfig(algo="td3", seeds=(0,), policy_width=WIDTH, q_width=WIDTH), OBS, ACT)
    sd, clip = ours.hp.policy_noise, ours.hp.noise_clip
    theirs = SB3TD3("MlpPolicy", "Pendulum-v1", learning_rate=3e-4, batch_size=BATCH, tau=0.005, gamma=0.99,
                    policy_delay=2, target_policy_noise=sd, target_noise_clip=clip,
                    policy_kwargs={"net_arch": [WIDTH, WIDTH]}, device="cpu", seed=0)
    theirs.set_logger(Logger(None, []))
    _copy(ours.actor.net, 0, theirs.actor.mu)
    for i, qnet in enumerate(theirs.critic.q_networks):
        _copy(ours.q.net, i, qnet)
    theirs.actor_target.load_state_dict(theirs.actor.state_dict())
    theirs.critic_target.load_state_dict(theirs.critic.state_dict())
    assert _gap(ours.actor.net, 0, theirs.actor.mu) == 0.0
    start = [w.clone() for w, _ in _ours_linears(ours.actor.net, 0)]

    rng = np.random.default_rng(0)
    for i in range(6):
        b = {k: torch.as_tensor(rng.standard_normal(s), dtype=torch.float32) for k, s in
             {"obs": (BATCH, OBS), "next_obs": (BATCH, OBS), "rew": (BATCH,)}.items()}
        b["act"] = torch.as_tensor(rng.uniform(-1, 1, (BATCH, ACT)), dtype=torch.float32)
        b["done"] = torch.as_tensor(rng.random(BATCH) < 0.2, dtype=torch.float32)
        samples = ReplayBufferSamples(b["obs"], b["act"], b["next_obs"], b["done"][:, None], b["rew"][:, None], None)
        theirs.replay_buffer.sample = lambda *a, s=samples, **k: s
        torch.manual_seed(100 + i)
        noise = torch.empty(BATCH, ACT).normal_(0, sd)  # the draw SB3's train makes next
        ours.noise.normal = lambda *shape, n=noise: (n / sd).reshape(1, *shape)
        torch.manual_seed(100 + i)
        theirs.train(gradient_steps=1, batch_size=BATCH)
        ours.update({k: v.unsqueeze(0) for k, v in b.items()})

    moved = max((w - w0).abs().max().item() for (w, _), w0 in zip(_ours_linears(ours.actor.net, 0), start))
    assert moved > 1e-4  # the actor did learn: the agreement below is not of two idle nets
    theirs.env.close()
    assert _gap(ours.actor.net, 0, theirs.actor.mu) < 1e-5
    assert _gap(ours.actor_target.net, 0, theirs.actor_target.mu) < 1e-5
    for i in range(2):
        assert _gap(ours.q.net, i, theirs.critic.q_networks[i]) < 1e-5
        assert _gap(ours.q_target.net, i, theirs.critic_target.q_networks[i]) < 1e-5


def test_our_loop_stores_the_transitions_sb3_stores_for_the_same_actions(monkeypatch):
    """Same env, seed and actions (300 uniform-random steps of Hopper, whose episodes end by falling): our loop
    and SB3's collect_rollouts put the same observations, rewards, episode-final observations and `done`
    (terminated, not truncated) in the replay. With the update check above this leaves only the random draws."""
    from stable_baselines3 import TD3 as SB3TD3

    from d2rl import envs
    from d2rl.replay import ReplayBuffer
    from d2rl.tracking import MemorySink
    from d2rl.train import train

    steps, seen = 300, []
    add = ReplayBuffer.add

    def recording_add(self, obs, act, rew, next_obs, done, first=None):
        seen.append([t[0].numpy().copy() for t in (obs, act, rew, next_obs, done)])
        add(self, obs, act, rew, next_obs, done, first)

    monkeypatch.setattr(ReplayBuffer, "add", recording_add)
    cfg = RunConfig(algo="td3", env="gym:Hopper-v5", seeds=(0,), steps=steps, eval_every=steps, eval_episodes=1,
                    policy_width=8, q_width=8).replace(hp={"start_steps": steps})
    train(cfg, MemorySink(), progress=False)
    ours = [np.stack(col) for col in zip(*seen, strict=True)]
    assert len(seen) == steps and ours[4].sum() >= 3  # several episodes ended by termination

    model = SB3TD3("MlpPolicy", envs.make("gym:Hopper-v5", seed=0), learning_starts=steps, seed=0,
                   policy_kwargs={"net_arch": [8, 8]}, device="cpu")
    actions = iter(ours[1])
    model._sample_action = lambda *a, **k: (lambda x: (x[None], x[None]))(next(actions))
    model.learn(total_timesteps=steps)
    model.env.close()
    rb = model.replay_buffer
    theirs = [rb.observations[:steps, 0], rb.actions[:steps, 0], rb.rewards[:steps, 0],
              rb.next_observations[:steps, 0], rb.dones[:steps, 0] * (1 - rb.timeouts[:steps, 0])]
    for name, a, b in zip(("obs", "act", "rew", "next_obs", "done"), ours, theirs, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6, err_msg=name)


def test_exploring_action_matches_sb3s_on_the_same_weights_and_noise():
    """After the random start both act with the policy plus Gaussian noise of 0.1 max action, clipped to the
    bounds: on the same weights and the same noise draw, our action equals the one SB3 stores (in [-1, 1])."""
    from stable_baselines3 import TD3 as SB3TD3
    from stable_baselines3.common.noise import ActionNoise

    class Fixed(ActionNoise):
        value = np.zeros(ACT)

        def __call__(self) -> np.ndarray:
            return self.value

    ours = TD3(RunConfig(algo="td3", seeds=(0,), policy_width=WIDTH, q_width=WIDTH), OBS, ACT)
    noise = Fixed()
    theirs = SB3TD3("MlpPolicy", "Pendulum-v1", action_noise=noise, policy_kwargs={"net_arch": [WIDTH, WIDTH]},
                    device="cpu", seed=0)
    _copy(ours.actor.net, 0, theirs.actor.mu)
    rng = np.random.default_rng(1)
    for _ in range(20):
        obs = rng.standard_normal((1, OBS)).astype(np.float32)
        noise.value = rng.normal(0, 0.5, ACT)  # wide, so that some actions are clipped
        ours.noise.normal = lambda *shape: torch.as_tensor(noise.value / ours.hp.exploration_noise,
                                                           dtype=torch.float32).reshape(1, *shape)
        theirs._last_obs = obs
        _, stored = theirs._sample_action(learning_starts=0, action_noise=noise)
        np.testing.assert_allclose(ours.act(torch.as_tensor(obs), explore=True).numpy(), stored, atol=1e-6)
    theirs.env.close()
