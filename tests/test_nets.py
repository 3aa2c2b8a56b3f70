"""Architectures: shapes, gradients, dense inputs, parameter counts, packed members, srank."""

import pytest
import torch
from torch import nn

from d2rl.nets import ARCHS, PaperInitTrunk, make_net, param_count, seeded_members
from d2rl.srank import srank, srank_of

IN, OUT, W = 7, 3, 16


@pytest.mark.parametrize("arch", sorted(ARCHS))
@pytest.mark.parametrize("depth", range(1, 9))
@pytest.mark.parametrize("members", [1, 3])
def test_shapes_and_gradients_reach_every_layer(arch, depth, members):
    net = make_net(arch, IN, OUT, depth, W, members)
    x = torch.randn(members, 5, IN)
    y = net(x)
    assert y.shape == (members, 5, OUT)
    y.square().sum().backward()
    for name, p in net.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, f"{arch} depth {depth}: no gradient at {name}"
    assert net.packed_features(x).shape == (members, 5, W)


@pytest.mark.parametrize("arch", sorted(ARCHS))
def test_single_member_accepts_any_leading_shape(arch):
    net = make_net(arch, IN, OUT, 3, W)
    assert net(torch.randn(IN)).shape == (OUT,)
    assert net(torch.randn(4, 2, IN)).shape == (4, 2, OUT)


def test_wrong_member_axis_is_an_error():
    net = make_net("mlp", IN, OUT, 2, W, members=3)
    with pytest.raises(ValueError, match="K=3"):
        net(torch.randn(2, 5, IN))


def test_unknown_arch_names_choices():
    with pytest.raises(ValueError, match=f"valid choices: {', '.join(sorted(ARCHS))}"):
        make_net("densenet", IN, OUT, 2, W)


@pytest.mark.parametrize("depth", range(1, 9))
def test_parameter_counts_match_the_paper_forms(depth):
    mlp = param_count(make_net("mlp", IN, OUT, depth, W))
    d2rl = param_count(make_net("d2rl", IN, OUT, depth, W))
    resnet = param_count(make_net("resnet", IN, OUT, depth, W))
    # mlp: first layer, L-1 square layers, head
    assert mlp == (IN * W + W) + (depth - 1) * (W * W + W) + (W * OUT + OUT)
    # d2rl: the paper's listing, nn.Linear(W + in, W) for every layer after the first
    concat_form = nn.Sequential(nn.Linear(IN, W), *[nn.Linear(W + IN, W) for _ in range(depth - 1)], nn.Linear(W, OUT))
    assert d2rl == param_count(concat_form)
    assert d2rl - mlp == (depth - 1) * IN * W
    assert resnet == mlp
    assert param_count(make_net("d2rl", IN, OUT, depth, W, members=3)) == 3 * d2rl


@pytest.mark.parametrize("depth", range(2, 9))
def test_d2rl_layers_after_the_first_receive_the_input(depth):
    """Hold h_1 fixed and change x: every later layer's output must move (dense connection)."""
    torch.manual_seed(0)
    net = make_net("d2rl", IN, OUT, depth, W)
    x1, x2 = torch.randn(1, 4, IN), torch.randn(1, 4, IN)
    h = torch.relu(net.first(x1))
    for j, (hidden, skip) in enumerate(zip(net.hidden, net.skip)):
        a = hidden(h, acc=skip(x1))
        b = hidden(h, acc=skip(x2))
        assert not torch.allclose(a, b), f"layer {j + 2} ignores the network input"
    # and the split form equals the paper's explicit concatenation
    x = torch.randn(1, 6, IN)
    h = torch.relu(net.first(x))
    for layer in range(2, depth + 1):
        w = net.layer_weight(layer, 0)
        bias = net.skip[layer - 2].bias[0, 0]
        h = torch.relu(torch.cat([h, x], -1) @ w + bias)
    torch.testing.assert_close(h, net.features(x), rtol=1e-5, atol=1e-6)


def test_resnet_adds_instead_of_concatenating():
    net = make_net("resnet", IN, OUT, 3, W)
    x = torch.randn(1, 4, IN)
    h1 = torch.relu(net.layers[0](x))
    h2 = torch.relu(net.layers[1](h1)) + h1
    h3 = torch.relu(net.layers[2](h2)) + h2
    torch.testing.assert_close(net.features(x), h3)


@pytest.mark.parametrize("arch", sorted(ARCHS))
def test_packed_member_equals_its_single_net(arch):
    seeds = [3, 5, 8]
    packed = seeded_members(lambda m: make_net(arch, IN, OUT, 4, W, m), seeds, salt=1)
    x = torch.randn(3, 5, IN)
    for k, s in enumerate(seeds):
        single = seeded_members(lambda m: make_net(arch, IN, OUT, 4, W, m), [s], salt=1)
        torch.testing.assert_close(packed(x)[k], single(x[k : k + 1])[0], rtol=1e-5, atol=1e-6)
    # members are different networks
    assert not torch.allclose(packed(x)[0], packed(x[[1, 0, 2]])[1])


def test_srank_on_matrices_of_known_rank():
    torch.manual_seed(0)
    for r in (1, 5, 20):
        m = torch.randn(200, r, dtype=torch.float64) @ torch.randn(r, 64, dtype=torch.float64)
        assert srank_of(m) <= r
        assert srank_of(m, delta=1e-9) == r
    assert srank(torch.tensor([1.0, 1.0, 1.0, 1.0])) == 4
    # 99% of the mass in the first value: srank 1
    assert srank(torch.tensor([99.0, 0.5, 0.5])) == 1
    assert srank(torch.tensor([98.0, 1.0, 1.0])) == 2
    assert srank(torch.zeros(3)) == 0
    assert srank_of(torch.eye(50)) == 50


@pytest.mark.parametrize("arch", sorted(ARCHS))
def test_bf16_hidden_layers_keep_fp32_head_and_gradients(arch):
    """bf16 autocast runs the hidden matmuls in bfloat16; outputs and gradients stay fp32 and close."""
    from d2rl.nets import set_precision

    torch.manual_seed(0)
    net = make_net(arch, 11, 3, depth=4, width=64, members=2)
    x = torch.randn(2, 32, 11)
    ref = net(x)
    set_precision(net, "bf16")
    y = net(x)
    assert y.dtype == torch.float32 and not torch.equal(y, ref)
    torch.testing.assert_close(y, ref, rtol=0.05, atol=0.05)
    y.sum().backward()
    assert all(p.grad is not None and p.grad.dtype == torch.float32 for p in net.parameters())
    with pytest.raises(ValueError, match="valid choices: fp32, bf16"):
        set_precision(net, "fp16")


def test_d2rl_init_draws_all_x_rows_as_one_block():
    """The random stream is consumed as when the x-rows of all layers were one [in, (L-1) W] weight,
    so a seed gives the same initial network as runs logged before the per-layer split."""
    from d2rl.nets import _uniform

    torch.manual_seed(0)
    net = make_net("d2rl", IN, OUT, 3, W)
    torch.manual_seed(0)
    _uniform((1, W, OUT), W), _uniform((1, 1, OUT), W)  # head
    _uniform((1, IN, W), IN), _uniform((1, 1, W), IN)  # first layer
    w_x, b_x = _uniform((1, IN, 2 * W), W + IN), _uniform((1, 1, 2 * W), W + IN)
    w_h = [_uniform((1, W, W), W + IN) for _ in range(2)]
    for j in range(2):
        torch.testing.assert_close(net.skip[j].weight, w_x[..., j * W : (j + 1) * W], rtol=0, atol=0)
        torch.testing.assert_close(net.skip[j].bias, b_x[..., j * W : (j + 1) * W], rtol=0, atol=0)
        torch.testing.assert_close(net.hidden[j].weight, w_h[j], rtol=0, atol=0)


@pytest.mark.parametrize("init", ["default", "xavier"])
def test_untrained_weight_srank_is_equal_across_architectures(init):
    """`hidden_weight` is the width x width block acting on h_{L-1} for every architecture, so untrained
    networks have equal weight srank in expectation; D2RL's full (width + in) x width matrix does not."""
    from d2rl.nets import INITS

    assert init in INITS
    mean = {}
    for arch in ("mlp", "d2rl", "resnet"):
        ranks, full = [], []
        for seed in range(4):
            torch.manual_seed(seed)
            net = make_net(arch, 23, 1, 4, 256, init=init)
            assert net.hidden_weight(0).shape == (256, 256)
            ranks.append(srank_of(net.hidden_weight(0)))
            full.append(srank_of(net.layer_weight(4, 0) if arch == "d2rl" else net.hidden_weight(0)))
        mean[arch] = (sum(ranks) / len(ranks), sum(full) / len(full))
    assert max(m for m, _ in mean.values()) - min(m for m, _ in mean.values()) <= 1.0, mean
    assert mean["d2rl"][1] - mean["mlp"][1] > 4.0, mean  # the old full-matrix measure favours D2RL by shape


def test_hidden_weight_is_the_block_acting_on_the_previous_hidden_layer():
    torch.manual_seed(0)
    d2rl = make_net("d2rl", IN, OUT, 3, W)
    assert torch.equal(d2rl.hidden_weight(0), d2rl.layer_weight(3, 0)[:W])  # the h-rows of [h; x]
    mlp = make_net("mlp", IN, OUT, 3, W)
    assert torch.equal(mlp.hidden_weight(0), mlp.layers[-1].weight[0])
    assert make_net("resnet", IN, OUT, 1, W).hidden_weight(0).shape == (IN, W)  # depth 1: the first layer


@pytest.mark.parametrize("arch", [a for a in sorted(ARCHS) if not issubclass(ARCHS[a], PaperInitTrunk)])
@pytest.mark.parametrize("init", ["xavier", "orthogonal"])
def test_init_schemes_draw_each_paper_layer_per_member(arch, init):
    """Each member's layer (D2RL: the whole [h; x] weight) is drawn as one matrix; biases are zero."""
    import math

    net = make_net(arch, IN, OUT, 3, W, members=2, init=init)
    with torch.no_grad():
        for blocks in net.paper_layers():
            for k in range(2):
                w = torch.cat([b.weight[k] for b in blocks]).T  # [out, in]
                if init == "xavier":
                    assert float(w.abs().max()) <= math.sqrt(6 / sum(w.shape))
                else:
                    small = min(w.shape)
                    gram = w @ w.T if w.shape[0] <= w.shape[1] else w.T @ w
                    torch.testing.assert_close(gram, torch.eye(small), rtol=0, atol=1e-5)
            assert all(float(b.bias.abs().max()) == 0 for b in blocks if b.bias is not None)
        assert not torch.equal(net.head.weight[0], net.head.weight[1])
    with pytest.raises(ValueError, match="unknown init 'he'; valid choices: default, xavier, orthogonal"):
        make_net(arch, IN, OUT, 2, W, init="he")
