"""Agents: packed members update exactly as separate single-seed agents would."""

import pytest
import torch

from d2rl.agents import make
from d2rl.config import RunConfig

OBS, ACT, B = 5, 2, 32


def batch(k: int, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {"obs": torch.randn(k, B, OBS, generator=g), "act": torch.rand(k, B, ACT, generator=g) * 2 - 1,
            "rew": torch.randn(k, B, generator=g), "next_obs": torch.randn(k, B, OBS, generator=g),
            "done": (torch.rand(k, B, generator=g) < 0.1).float()}


def member_params(agent, k):
    out = {}
    for name, mod in agent.modules().items():
        for pname, t in mod.state_dict().items():
            m = t.shape[0] // agent.K
            out[f"{name}.{pname}"] = t[k * m : (k + 1) * m]
    return out


@pytest.mark.parametrize("algo", ["sac", "td3", "ddpg"])
@pytest.mark.parametrize("arch", ["mlp", "d2rl", "resnet"])
def test_packed_update_equals_single_updates(algo, arch):
    seeds = (0, 1, 2)
    cfg = RunConfig(algo=algo, policy_arch=arch, policy_depth=3, q_arch=arch, q_depth=2,
                    policy_width=16, q_width=24, seeds=seeds)
    packed = make(cfg, (OBS,), ACT)
    singles = [make(cfg.replace(seeds=(s,)), (OBS,), ACT) for s in seeds]
    for k in range(3):  # same starting weights, from each member's own seed
        for name, t in member_params(packed, k).items():
            torch.testing.assert_close(t, member_params(singles[k], 0)[name], rtol=0, atol=0)
    for step in range(3):  # several steps: covers TD3's delayed actor update
        b = batch(3, seed=step)
        out = packed.update(b)
        outs = [a.update({n: v[k : k + 1] for n, v in b.items()}) for k, a in enumerate(singles)]
        for name in out:
            torch.testing.assert_close(out[name], torch.cat([o[name] for o in outs]), rtol=1e-4, atol=1e-5)
    for k in range(3):
        single = member_params(singles[k], 0)
        for name, t in member_params(packed, k).items():
            torch.testing.assert_close(t, single[name], rtol=1e-4, atol=1e-5, msg=f"{algo} member {k} {name}")
    if algo == "sac":
        torch.testing.assert_close(packed.log_alpha, torch.cat([a.log_alpha for a in singles]))


def test_members_are_independent_streams():
    cfg = RunConfig(algo="sac", seeds=(0, 1), policy_width=8, q_width=8)
    a = make(cfg, (OBS,), ACT)
    acts = a.act(torch.zeros(2, OBS), explore=True)
    assert not torch.allclose(acts[0], acts[1])


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_state_dict_round_trip_is_plain_tensors(algo, precision, tmp_path):
    """A restored agent continues exactly (in bf16 too: its bf16 weight copies are rebuilt from the fp32 ones)."""
    cfg = RunConfig(algo=algo, seeds=(0, 1), policy_width=8, q_width=8, hp=(("precision", precision),))
    a = make(cfg, (OBS,), ACT)
    a.update(batch(2))
    torch.save(a.state_dict(), tmp_path / "a.pt")
    b = make(cfg, (OBS,), ACT)
    b.load_state_dict(torch.load(tmp_path / "a.pt", weights_only=True))
    nb = batch(2, seed=9)
    out_a, out_b = a.update(nb), b.update(nb)
    for n in out_a:
        torch.testing.assert_close(out_a[n], out_b[n])


def test_sac_paper_defaults():
    from d2rl.agents.sac import SACParams

    hp = SACParams()
    assert (hp.lr_policy, hp.lr_q, hp.lr_alpha, hp.batch_size, hp.gamma, hp.init_alpha) == (
        3e-4, 3e-4, 1e-4, 256, 0.99, 0.1)
    a = make(RunConfig(algo="sac", policy_width=8, q_width=8), (OBS,), ACT)
    assert a.target_entropy == -ACT
    assert torch.allclose(a.log_alpha.exp(), torch.tensor([0.1]))


def test_td3_and_ddpg_defaults():
    from d2rl.agents.td3 import DDPGParams, TD3Params

    t = TD3Params()
    assert (t.policy_noise, t.noise_clip, t.policy_delay, t.exploration_noise, t.tau, t.n_q) == (
        0.2, 0.5, 2, 0.1, 0.005, 2)
    d = DDPGParams()
    assert (d.policy_noise, d.policy_delay, d.n_q, d.tau) == (0.0, 1, 1, 0.005)


def test_sac_log_std_is_clamped():
    from d2rl.agents.common import LOG_STD_MAX, LOG_STD_MIN, GaussianActor

    actor = GaussianActor("mlp", OBS, ACT, 2, 8, 1)
    with torch.no_grad():
        actor.net.head.bias[..., ACT:] = 50.0
    a, logp = actor.sample(torch.randn(1, 4, OBS), torch.zeros(1, 4, ACT))
    assert torch.isfinite(logp).all() and (LOG_STD_MIN, LOG_STD_MAX) == (-5.0, 2.0)


def test_flat_adam_matches_torch_adam_over_separate_tensors():
    from d2rl.agents.common import FlatAdam

    torch.manual_seed(0)
    ref = [torch.randn(3, 4, requires_grad=True), torch.randn(5, requires_grad=True)]
    mine = [t.detach().clone().requires_grad_(True) for t in ref]
    ref_opt = torch.optim.Adam(ref, lr=1e-2, fused=True)
    opt = FlatAdam(mine, lr=1e-2)
    assert all(p.data.data_ptr() != q.data_ptr() for p, q in zip(mine, ref))
    for _ in range(4):
        x = torch.randn(4)
        for ps, o in ((ref, ref_opt), (mine, opt)):
            o.zero_grad()
            ((ps[0] @ x).pow(2).sum() + ps[1].sin().sum()).backward()
            o.step()
        for p, q in zip(mine, ref):
            torch.testing.assert_close(p, q, rtol=1e-6, atol=1e-7)
    # every parameter is a view into the flat buffer, and stays one after steps; the gradient buffer
    # holds the last gradients, in order
    flat = opt.flat.data
    assert mine[0].data_ptr() == flat.data_ptr() and mine[1].data_ptr() == flat[12:].data_ptr()
    torch.testing.assert_close(opt.flat.grad, torch.cat([p.grad.reshape(-1) for p in mine]), rtol=0, atol=0)
    opt.zero_grad()
    assert all(p.grad is None for p in mine)


def test_bf16_copies_follow_the_fp32_weights():
    """bf16 trunks compute with bfloat16 copies refreshed after each step; the fp32 weights stay the master."""
    cfg = RunConfig(algo="sac", seeds=(0, 1), policy_width=16, q_width=16, q_arch="d2rl", q_depth=3,
                    hp=(("precision", "bf16"),))
    a = make(cfg, (OBS,), ACT)
    layers = [m for m in a.q.modules() if getattr(m, "low", None) is not None]
    assert len(layers) == 5 and a.q.net.head.low is None  # first, 2 hidden, 2 skip; not the head
    a.update(batch(2))
    for net in (a.actor, a.q, a.q_target):
        for layer in (m for m in net.modules() if getattr(m, "low", None) is not None):
            assert layer.weight.dtype == torch.float32 and layer.low[0].dtype == torch.bfloat16
            torch.testing.assert_close(layer.low[0], layer.weight.detach().bfloat16(), rtol=0, atol=0)
    # gradients reached the fp32 master through the copies
    assert float(a.q_opt.flat.grad.abs().sum()) > 0
    copies = [t for t in a.q_opt.flat.leaves if t.dtype == torch.bfloat16]
    assert len(copies) == 8 and all(c.grad is not None and c.grad.dtype == torch.bfloat16 for c in copies)


def test_sac_policy_step_leaves_the_critic_gradients_alone():
    """The actor's backward runs through Q but must not compute (or add to) Q's weight gradients."""
    cfg = RunConfig(algo="sac", seeds=(0,), policy_width=8, q_width=8)
    a = make(cfg, (OBS,), ACT)
    b = batch(1)
    grads = []
    step = a.q_opt.step
    a.q_opt.step = lambda: (step(), grads.append(a.q_opt.flat.grad.clone()))
    a.update(b)
    assert float(grads[0].abs().sum()) > 0
    torch.testing.assert_close(a.q_opt.flat.grad, grads[0], rtol=0, atol=0)
    assert float(a.pi_opt.flat.grad.abs().sum()) > 0 and float(a.log_alpha.grad.abs().sum()) > 0
