"""SimBa and BroNet (claim 10): block definitions, initialisation, parameter counts, packed members, and
SimBa's running observation normalisation (updated only in training, checkpointed and restored by resume)."""

import math

import numpy as np
import pytest
import torch
from torch.nn import functional as F

from d2rl import agents, nets
from d2rl.config import ConfigError, RunConfig
from d2rl.nets import RunningObsNorm, make_net, param_count, sac_params, seeded_members
from d2rl.tracking import MemorySink
from d2rl.train import build, load_checkpoint, restore, train
from d2rl.validate import validate

MODERN = ("simba", "bronet")
IN, OUT, W = 7, 3, 16


@pytest.mark.parametrize("arch", MODERN)
@pytest.mark.parametrize("depth", [1, 2, 5])
@pytest.mark.parametrize("members", [1, 3])
def test_shapes_and_gradients_reach_every_layer(arch, depth, members):
    net = make_net(arch, IN, OUT, depth, W, members)
    x = torch.randn(members, 5, IN)
    y = net(x)
    assert y.shape == (members, 5, OUT) and net.packed_features(x).shape == (members, 5, W)
    if members == 1:
        assert net(torch.randn(IN)).shape == (OUT,)
    y.square().sum().backward()
    names = [n for n, _ in net.named_parameters()]
    assert sum(".norm" in n or "_norm" in n for n in names) >= depth  # the LayerNorms are trained parameters
    for name, p in net.named_parameters():
        assert p.shape[0] == members, f"{name} has no member axis"
        assert p.grad is not None and p.grad.abs().sum() > 0, f"{arch} depth {depth}: no gradient at {name}"


def _ln(x, g, b):
    return F.layer_norm(x, x.shape[-1:], eps=1e-6) * g + b


def _dense(layer, x, k=0):
    return x @ layer.weight[k] + layer.bias[k]


def test_simba_is_the_papers_block_stack():
    """x_norm -> Dense -> [x + Dense(ReLU(Dense_4W(LN(x))))] x L -> LN -> head, written out by hand."""
    torch.manual_seed(0)
    net = make_net("simba", IN, OUT, 3, W)
    net.obs_norm.update(torch.randn(1, 50, IN) * 3 + 2)
    with torch.no_grad():  # non-trivial LayerNorm gains, so that a missing or misplaced one shows
        for p in net.parameters():
            p.add_(0.1 * torch.randn_like(p))
    x = torch.randn(1, 4, IN) * 3 + 2
    h = (x - net.obs_norm.mean.float()) / torch.sqrt(net.obs_norm.var.float() + 1e-8)
    h = _dense(net.embed, h)
    assert net.blocks[0].up.weight.shape == (1, W, 4 * W)
    for b in net.blocks:
        h = h + _dense(b.down, torch.relu(_dense(b.up, _ln(h, b.norm.weight[0], b.norm.bias[0]))))
    h = _ln(h, net.final_norm.weight[0], net.final_norm.bias[0])
    torch.testing.assert_close(net(x), _dense(net.head, h), rtol=1e-5, atol=1e-5)


def test_bronet_is_the_papers_block_stack():
    """ReLU(LN(Dense(x))) -> [x + LN(Dense(ReLU(LN(Dense(x)))))] x L -> head (no final LN), by hand."""
    torch.manual_seed(0)
    net = make_net("bronet", IN, OUT, 2, W)
    with torch.no_grad():
        for p in net.parameters():
            p.add_(0.1 * torch.randn_like(p))
    x = torch.randn(1, 4, IN)
    h = torch.relu(_ln(_dense(net.embed, x), net.embed_norm.weight[0], net.embed_norm.bias[0]))
    for b in net.blocks:
        r = torch.relu(_ln(_dense(b.fc1, h), b.norm1.weight[0], b.norm1.bias[0]))
        h = h + _ln(_dense(b.fc2, r), b.norm2.weight[0], b.norm2.bias[0])
    torch.testing.assert_close(net(x), _dense(net.head, h), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("depth", [1, 2, 4])
def test_parameter_counts_match_a_hand_count(depth):
    simba = param_count(make_net("simba", IN, OUT, depth, W))
    bronet = param_count(make_net("bronet", IN, OUT, depth, W))
    ln = 2 * W  # gain and bias
    # simba: embed, L x (LN, W->4W, 4W->W), final LN, head
    assert simba == (IN * W + W) + depth * (ln + (W * 4 * W + 4 * W) + (4 * W * W + W)) + ln + (W * OUT + OUT)
    # bronet: embed + LN, L x (2 x (Dense W->W + LN)), head
    assert bronet == (IN * W + W) + ln + depth * 2 * (W * W + W + ln) + (W * OUT + OUT)
    assert param_count(make_net("simba", IN, OUT, depth, W, members=3)) == 3 * simba
    assert sum(b.numel() for b in make_net("simba", IN, OUT, depth, W).buffers()) == 2 * IN + 1  # stats, not params
    # SAC per seed: policy [obs -> 2 act] + twin Q [obs + act -> 1]
    c = sac_params("bronet", depth, W, 17, 6)
    assert c["total"] == c["policy"] + c["q"]
    assert c["q"] == 2 * param_count(make_net("bronet", 23, 1, depth, W))
    assert c["policy"] == param_count(make_net("bronet", 17, 12, depth, W))


def test_param_cli_prints_counts_and_refuses_bad_input(capsys):
    assert nets._main(["--params", "--obs", "17", "--act", "6", "--width", "64", "mlp:2", "simba:1"]) == 0
    out = capsys.readouterr().out
    assert f"{sac_params('simba', 1, 64, 17, 6)['total']}" in out and "mlp" in out
    for bad in (["--width", "64", "simba:0"], ["--width", "6x", "mlp:2"], ["--width", "64", "densenet:2"]):
        with pytest.raises(SystemExit) as e:
            nets._main(["--params", "--obs", "17", "--act", "6", *bad])
        assert e.value.code == 2
    assert "valid" not in out  # the good call printed no error


@pytest.mark.parametrize("arch", MODERN)
def test_members_are_independent(arch):
    """Changing member 0's input, weights or observation statistics leaves member 1's output unchanged."""
    torch.manual_seed(0)
    net = make_net(arch, IN, OUT, 2, W, members=2)
    x = torch.randn(2, 5, IN)
    ref = net(x)[1].detach()
    x2 = x.clone()
    x2[0] += 1.0
    torch.testing.assert_close(net(x2)[1], ref, rtol=0, atol=0)
    with torch.no_grad():
        for p in net.parameters():
            p[0].add_(0.5)
    torch.testing.assert_close(net(x)[1], ref, rtol=0, atol=0)
    assert not torch.allclose(net(x)[0], ref)
    if arch == "simba":
        net.obs_norm.update(torch.stack([torch.randn(4, IN) * 5, x[1, :4]]))
        assert not torch.equal(net.obs_norm.mean[0], net.obs_norm.mean[1])
        fresh = make_net(arch, IN, OUT, 2, W, members=1)
        fresh.obs_norm.update(x[1:2, :4])
        torch.testing.assert_close(net.obs_norm.mean[1], fresh.obs_norm.mean[0], rtol=0, atol=0)


@pytest.mark.parametrize("arch", MODERN)
def test_packed_member_equals_its_single_net(arch):
    seeds = [3, 5]
    packed = seeded_members(lambda m: make_net(arch, IN, OUT, 2, W, m), seeds, salt=1)
    x = torch.randn(2, 5, IN)
    for k, s in enumerate(seeds):
        single = seeded_members(lambda m: make_net(arch, IN, OUT, 2, W, m), [s], salt=1)
        torch.testing.assert_close(packed(x)[k], single(x[k : k + 1])[0], rtol=1e-5, atol=1e-6)


def _orthogonal(w: torch.Tensor, gain: float) -> bool:
    w = w.T  # [out, in]
    gram = w @ w.T if w.shape[0] <= w.shape[1] else w.T @ w
    return torch.allclose(gram, gain**2 * torch.eye(gram.shape[0]), atol=1e-4)


def test_papers_initialisations():
    """SimBa: embed and head orthogonal gain 1, blocks He-normal (truncated); BroNet: every kernel orthogonal
    gain sqrt 2; zero biases, LayerNorm gain 1 bias 0."""
    torch.manual_seed(0)
    s = make_net("simba", 64, 5, 2, 128, members=2)
    b = make_net("bronet", 64, 5, 2, 128, members=2)
    for k in range(2):
        assert _orthogonal(s.embed.weight[k], 1.0) and _orthogonal(s.head.weight[k], 1.0)
        for layer in (b.embed, b.head, *[fc for blk in b.blocks for fc in (blk.fc1, blk.fc2)]):
            assert _orthogonal(layer.weight[k], math.sqrt(2))
    for blk in s.blocks:
        for layer in (blk.up, blk.down):
            fan_in = layer.weight.shape[1]
            sd = float(layer.weight.detach().std())
            assert abs(sd - math.sqrt(2 / fan_in)) < 0.05 * math.sqrt(2 / fan_in)  # He: variance 2 / fan_in
            bound = 2 * math.sqrt(2 / fan_in) / 0.8796 + 1e-6  # truncated at 2 sd
            assert float(layer.weight.detach().abs().max()) <= bound
    for net in (s, b):
        for name, p in net.named_parameters():
            if name.endswith("bias"):
                assert float(p.detach().abs().max()) == 0, name
            elif "norm" in name:
                assert torch.equal(p, torch.ones_like(p)), name


@pytest.mark.parametrize("arch", MODERN)
def test_init_scheme_keeps_the_papers_initialisation(arch):
    """An agent's `init` (SAC: xavier, the D2RL authors') names the paper-era trunks' scheme; SimBa and BroNet
    keep their own papers' draws under every scheme, and an unknown scheme still fails."""
    nets_by_init = {}
    for init in nets.INITS:
        torch.manual_seed(0)
        nets_by_init[init] = make_net(arch, IN, OUT, 2, W, init=init)
    for init, net in nets_by_init.items():
        for p, q in zip(net.parameters(), nets_by_init["default"].parameters()):
            assert torch.equal(p, q), init
    with pytest.raises(ValueError, match="unknown init 'he'; valid choices: default, xavier, orthogonal"):
        make_net(arch, IN, OUT, 2, W, init="he")


def test_running_obs_norm_matches_gymnasiums_running_mean_std():
    """The statistics follow scale_rl's RunningMeanStd (count from 1e-4, parallel update) batch by batch;
    features beyond those updated (Q's action inputs) pass through unchanged."""
    rng = np.random.default_rng(0)
    norm = RunningObsNorm(5, members=1)
    mean, var, count = np.zeros(3), np.ones(3), 1e-4
    for n in (1, 1, 7, 1, 30):
        x = rng.normal(3.0, 2.0, size=(n, 3))
        bm, bv = x.mean(0), x.var(0)
        delta, tot = bm - mean, count + n
        mean, var = mean + delta * n / tot, (var * count + bv * n + delta**2 * count * n / tot) / tot
        count = tot
        norm.update(torch.as_tensor(x)[None])
    np.testing.assert_allclose(norm.mean[0, 0, :3].numpy(), mean, rtol=1e-12)
    np.testing.assert_allclose(norm.var[0, 0, :3].numpy(), var, rtol=1e-12)
    assert float(norm.count) == pytest.approx(count)
    x = torch.randn(1, 4, 5)
    y = norm(x)
    assert torch.equal(y[..., 3:], x[..., 3:])  # untouched features: exactly the identity
    expect = (x[..., :3].double() - torch.as_tensor(mean)) / torch.sqrt(torch.as_tensor(var) + 1e-8)
    torch.testing.assert_close(y[..., :3], expect.float(), rtol=1e-5, atol=1e-5)


TINY = RunConfig(algo="sac", env="gym:Pendulum-v1", policy_arch="simba", policy_depth=1, q_arch="simba", q_depth=1,
                 policy_width=16, q_width=16, seeds=(0, 1), steps=400, eval_every=200, eval_episodes=2,
                 hp=(("batch_size", 32), ("start_steps", 100)))


def _stats(agent) -> list[torch.Tensor]:
    return [t.clone() for n in nets.obs_norms(agent.modules().values()) for t in (n.mean, n.var, n.count)]


def test_obs_stats_change_only_through_the_training_loops_observations():
    """Acting (explore or not), evaluation, TD targets, updates and srank only read the statistics; the twin Q
    and target Q normalisers see each seed's observation, so they agree with the policy's."""
    m = build(TINY)
    agent = m.agent
    norms = nets.obs_norms(agent.modules().values())
    assert len(norms) == 3  # actor, q, q_target
    obs = torch.randn(2, 3)
    nets.update_obs_norms(norms, obs)
    before = _stats(agent)
    agent.act(obs, explore=True)
    agent.act(obs, explore=False)
    batch = {"obs": torch.randn(2, 32, 3), "act": torch.rand(2, 32, 1) * 2 - 1, "rew": torch.randn(2, 32),
             "next_obs": torch.randn(2, 32, 3), "done": torch.zeros(2, 32)}
    agent.update(batch)
    agent.srank_metrics(batch["obs"], batch["act"])
    for a, b in zip(_stats(agent), before):
        assert torch.equal(a, b)
    actor, q, _ = norms
    torch.testing.assert_close(q.mean[::2, :, :3], actor.mean)  # seed k's first Q member
    torch.testing.assert_close(q.mean[1::2, :, :3], actor.mean)  # and its twin
    assert torch.equal(q.mean[..., 3:], torch.zeros_like(q.mean[..., 3:]))  # the action input stays unnormalised


def test_obs_stats_count_training_decisions_only_and_resume_restores_them(tmp_path):
    """End to end through train() and its checkpoint: after N decisions the count is N (evaluation's 2 x 200
    steps per point add nothing); a crash after the first checkpoint and a resume continue from the saved
    statistics (a resume that lost them would end at 200, not 400)."""

    class CrashingSink(MemorySink):
        def log(self, member, metrics, step):
            if step > 200:
                raise RuntimeError("simulated crash")
            super().log(member, metrics, step)

    ckpt = tmp_path / "ck"
    with pytest.raises(RuntimeError, match="simulated crash"):
        train(TINY, CrashingSink(), ckpt_dir=ckpt, progress=False)
    saved = load_checkpoint(ckpt / "checkpoint.pt")
    assert saved["step"] == 200
    for module in ("actor", "q", "q_target"):
        count = saved["agent"][module]["net.obs_norm.count"]
        assert torch.allclose(count, torch.tensor(200 + 1e-4, dtype=torch.float64))
    m = build(TINY)
    restore(m, ckpt / "checkpoint.pt")
    restored = nets.obs_norms([m.agent.actor])[0]
    assert torch.equal(restored.mean, saved["agent"]["actor"]["net.obs_norm.mean"])
    assert float(restored.var.sub(1).abs().max()) > 0.01  # real statistics, not the fresh ones
    train(TINY, MemorySink(), ckpt_dir=ckpt, progress=False)  # the resume path
    final = load_checkpoint(ckpt / "checkpoint.pt")
    assert final["step"] == 400
    for module in ("actor", "q", "q_target"):
        count = final["agent"][module]["net.obs_norm.count"]
        assert torch.allclose(count, torch.tensor(400 + 1e-4, dtype=torch.float64))


@pytest.mark.parametrize("change,match", [
    ({"algo": "curl", "obs": "pixels", "env": "dmc:cartpole-swingup"}, "normalises raw state observations"),
    ({"algo": "sac_her", "env": "fetch:FetchReach-v4"}, "normalises raw state observations"),
])
def test_simba_refuses_inputs_that_are_not_raw_states(change, match):
    with pytest.raises(ConfigError, match=match):
        validate(TINY.replace(**change))
    validate(TINY.replace(q_arch="mlp", q_depth=2, algo="td3", hp=()))  # raw states under another agent: fine
    assert "sac" in agents.ALGOS


# ---- claim 10 (analysis/claims.py): which architecture wins at this budget --------------------------------
def _race(levels: dict[str, float]):
    from test_analysis import FakeArtifact
    from test_analysis_rules import ANT, HOP, V, grid, prof, table

    variants = [V(label, label.lower(), 1) for label in levels]
    art = FakeArtifact("modern", "figure", claims=[10], variants=variants, baseline=variants[0].label,
                       treatment=variants[1].label, envs=[ANT, HOP], profiles=prof())
    df = table(grid({(label, e): level for label, level in levels.items() for e in (ANT, HOP)}))
    from analysis import claims

    res, _ = claims.evaluate(df, {"modern": art}, "quick", reps=300, only=[10])
    return res[0]


def test_claim10_names_the_winner_only_when_it_beats_every_other():
    from analysis.stats import INCONCLUSIVE, SUPPORTED

    clear = _race({"MLP": 10.0, "D2RL": 40.0, "SimBa": 90.0})
    assert clear.verdict == SUPPORTED and clear.artifacts == ["modern"]
    assert len(clear.tests) == 2 and all("highest IQM SimBa" in t.text for t in clear.tests)
    tie = _race({"MLP": 10.0, "D2RL": 90.0, "SimBa": 90.0})  # two at the top: no winner at this budget
    assert tie.verdict == INCONCLUSIVE


def test_policy_and_q_take_their_own_architectures():
    """policy_arch and q_arch are independent: a SimBa policy over an MLP twin Q has one normaliser (the
    policy's), a BroNet Q under an MLP policy none; both train one step."""
    cfg = TINY.replace(q_arch="mlp", q_depth=2)
    m = build(cfg)
    assert [type(n) for n in nets.obs_norms(m.agent.modules().values())] == [RunningObsNorm]
    assert isinstance(m.agent.actor.net, nets.SimBa) and isinstance(m.agent.q.net, nets.MLP)
    m2 = build(TINY.replace(policy_arch="mlp", policy_depth=2, q_arch="bronet", q_depth=2))
    assert nets.obs_norms(m2.agent.modules().values()) == [] and isinstance(m2.agent.q.net, nets.BroNet)
    assert len(m2.agent.q.net.blocks) == 2
    batch = {"obs": torch.randn(2, 32, 3), "act": torch.rand(2, 32, 1) * 2 - 1, "rew": torch.randn(2, 32),
             "next_obs": torch.randn(2, 32, 3), "done": torch.zeros(2, 32)}
    for agent in (m.agent, m2.agent):
        out = agent.update(batch)
        assert all(torch.isfinite(v).all() for v in out.values())
