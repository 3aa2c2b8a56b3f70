"""DDPG+HER: the reference code's pieces (normaliser, clipped target, action penalty, exploration, cycles)."""

from __future__ import annotations

import torch

from d2rl.agents.ddpg_her import DDPGHER, Normalizer
from d2rl.config import RunConfig

OBS, ACT = 13, 4


def agent(seeds=(0, 1), **hp) -> DDPGHER:
    cfg = RunConfig(algo="ddpg_her", env="fetch:FetchReach-v4", seeds=seeds, policy_depth=3, q_depth=3,
                    policy_width=32, q_width=32).replace(hp=hp)
    return DDPGHER(cfg, OBS, ACT)


def batch(K=2, B=64, seed=0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {"obs": torch.randn(K, B, OBS, generator=g), "act": torch.rand(K, B, ACT, generator=g) * 2 - 1,
            "rew": -torch.ones(K, B), "next_obs": torch.randn(K, B, OBS, generator=g), "done": torch.zeros(K, B)}


def test_normaliser_mean_std_clip_and_eps():
    n = Normalizer(2, 3, eps=0.01, clip=5.0)
    x = torch.stack([torch.randn(4000, 3) * 3 + 1, torch.full((4000, 3), 7.0)])
    n.update(x)
    z = n(x)
    assert torch.allclose(z[0].mean(0), torch.zeros(3), atol=0.05)
    assert torch.allclose(z[0].std(0), torch.ones(3), atol=0.05)
    assert torch.equal(z[1], torch.zeros(4000, 3))  # constant input: std floored at eps, no division by zero
    far = torch.full((2, 1, 3), 1e6)
    assert n(far).max() == 5.0


def test_target_is_clipped_to_the_fetch_return_range():
    a = agent(gamma=0.98)
    b = batch()
    for fill, bound in ((10.0, 0.0), (-1e4, -50.0)):  # target nets that claim too much, either way
        with torch.no_grad():
            for p in a.q_target.net.head.parameters():
                p.fill_(0.0)
            a.q_target.net.head.bias.fill_(fill)
        t = a.td_target(a._input(b["next_obs"]), b["rew"], b["done"])
        assert torch.allclose(t, torch.full_like(t, bound))
    with torch.no_grad():
        a.q_target.net.head.bias.fill_(-3.0)
    t = a.td_target(a._input(b["next_obs"]), b["rew"], b["done"])
    assert torch.allclose(t, torch.full_like(t, -1.0 + 0.98 * -3.0))  # inside the range: untouched


def test_action_penalty_enters_the_actor_loss():
    a, b = agent(action_l2=0.0), agent(action_l2=5.0)
    la, lb = a.update(batch())["loss/policy"], b.update(batch())["loss/policy"]
    assert (lb > la).all()


def test_exploration_takes_random_actions_at_the_stated_rate():
    a = agent(seeds=(0,), random_eps=0.3, exploration_noise=0.0)
    obs = torch.zeros(1, 4000, OBS)
    greedy = a.act(obs, explore=False)
    explored = a.act(obs, explore=True)
    replaced = (explored != greedy).any(-1).float().mean().item()
    assert abs(replaced - 0.3) < 0.03
    assert explored.abs().max() <= 1.0


def test_targets_move_once_per_cycle():
    a = agent(updates_per_cycle=3)
    before = [p.clone() for p in a.actor_target.parameters()]
    a.update(batch())
    a.update(batch())
    assert all(torch.equal(p, q) for p, q in zip(before, a.actor_target.parameters()))
    a.update(batch())
    assert not all(torch.equal(p, q) for p, q in zip(before, a.actor_target.parameters()))


def test_members_train_as_separate_runs():
    packed, single = agent(seeds=(0, 1)), agent(seeds=(1,))
    b = batch()
    for _ in range(3):
        packed.update(b)
        single.update({k: v[1:] for k, v in b.items()})
    x = torch.randn(1, 5, OBS)
    assert torch.allclose(packed.act(torch.cat([x, x]), explore=False)[1], single.act(x, explore=False)[0], atol=1e-5)


def test_state_dict_round_trip():
    a = agent()
    for i in range(4):
        a.update(batch(seed=i))
    b = agent()
    b.load_state_dict(a.state_dict())
    obs = torch.randn(2, OBS)
    assert torch.equal(a.act(obs, explore=True), b.act(obs, explore=True))
    assert torch.equal(a.norm.total, b.norm.total) and b.n_updates == 4
