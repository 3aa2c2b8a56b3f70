"""Our TD3 update, step for step, against Stable-Baselines3's TD3.train on the same weights and batches."""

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
    """Critic and actor losses, the policy delay, both targets and Adam: after 6 updates (3 actor steps) every
    weight agrees with SB3's to float rounding. Target smoothing noise is off on both sides (each draws its own)."""
    from stable_baselines3 import TD3 as SB3TD3
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.type_aliases import ReplayBufferSamples

    torch.manual_seed(0)
    ours = TD3(RunConfig(algo="td3", seeds=(0,), policy_width=WIDTH, q_width=WIDTH,
                         hp=(("policy_noise", 0.0),)), OBS, ACT)
    theirs = SB3TD3("MlpPolicy", "Pendulum-v1", learning_rate=3e-4, batch_size=BATCH, tau=0.005, gamma=0.99,
                    policy_delay=2, target_policy_noise=0.0, policy_kwargs={"net_arch": [WIDTH, WIDTH]},
                    device="cpu", seed=0)
    theirs.set_logger(configure(None, []))
    _copy(ours.actor.net, 0, theirs.actor.mu)
    for i, qnet in enumerate(theirs.critic.q_networks):
        _copy(ours.q.net, i, qnet)
    theirs.actor_target.load_state_dict(theirs.actor.state_dict())
    theirs.critic_target.load_state_dict(theirs.critic.state_dict())
    assert _gap(ours.actor.net, 0, theirs.actor.mu) == 0.0
    start = [w.clone() for w, _ in _ours_linears(ours.actor.net, 0)]

    rng = np.random.default_rng(0)
    for _ in range(6):
        b = {k: torch.as_tensor(rng.standard_normal(s), dtype=torch.float32) for k, s in
             {"obs": (BATCH, OBS), "next_obs": (BATCH, OBS), "rew": (BATCH,)}.items()}
        b["act"] = torch.as_tensor(rng.uniform(-1, 1, (BATCH, ACT)), dtype=torch.float32)
        b["done"] = torch.as_tensor(rng.random(BATCH) < 0.2, dtype=torch.float32)
        samples = ReplayBufferSamples(b["obs"], b["act"], b["next_obs"], b["done"][:, None], b["rew"][:, None], None)
        theirs.replay_buffer.sample = lambda *a, s=samples, **k: s
        theirs.train(gradient_steps=1, batch_size=BATCH)
        ours.update({k: v.unsqueeze(0) for k, v in b.items()})

    moved = max((w - w0).abs().max().item() for (w, _), w0 in zip(_ours_linears(ours.actor.net, 0), start))
    assert moved > 1e-4  # the actor did learn: the agreement below is not of two idle nets
    assert _gap(ours.actor.net, 0, theirs.actor.mu) < 1e-5
    assert _gap(ours.actor_target.net, 0, theirs.actor_target.mu) < 1e-5
    for i in range(2):
        assert _gap(ours.q.net, i, theirs.critic.q_networks[i]) < 1e-5
        assert _gap(ours.q_target.net, i, theirs.critic_target.q_networks[i]) < 1e-5
