"""bf16 autocast (`precision=bf16`): same functions to bfloat16 accuracy, fp32 outputs, every agent updates."""

import pytest
import torch

from d2rl import agents
from d2rl.config import ConfigError, RunConfig


def _batch(K: int, B: int, obs: tuple[int, ...], act: int, pixels: bool) -> dict[str, torch.Tensor]:
    def o() -> torch.Tensor:
        return torch.randint(0, 256, (K, B, *obs), dtype=torch.uint8) if pixels else torch.randn(K, B, *obs)

    return {"obs": o(), "act": torch.rand(K, B, act) * 2 - 1, "rew": torch.randn(K, B), "next_obs": o(),
            "done": torch.zeros(K, B)}


@pytest.mark.parametrize("algo", ["sac", "td3", "ddpg", "curl"])
def test_bf16_agents_update_with_finite_fp32_losses(algo):
    pixels = algo == "curl"
    obs = (9, 100, 100) if pixels else (5,)
    cfg = RunConfig(algo=algo, env="dmc:cartpole-swingup" if pixels else "gym:Pendulum-v1",
                    obs="pixels" if pixels else "states", policy_arch="d2rl", policy_depth=2, q_arch="d2rl",
                    q_depth=2, policy_width=32, q_width=32, seeds=(0, 1),
                    hp=(("batch_size", 8), ("precision", "bf16")))
    agent = agents.make(cfg, obs, 1)
    b = _batch(2, 8, obs, 1, pixels)
    for _ in range(2):
        out = agent.update(b)
    for name, v in out.items():
        assert v.dtype == torch.float32 and torch.isfinite(v).all(), name
    a = agent.act(b["obs"][:, 0], explore=False)
    assert a.dtype == torch.float32 and a.shape == (2, 1)


def test_bf16_pixel_encoder_close_to_fp32():
    from d2rl.agents.curl import PixelEncoder

    torch.manual_seed(0)
    enc = PixelEncoder(9, 84, 50, 4, 32, members=2, tanh=False)
    x = enc.prepare(torch.randint(0, 256, (2, 4, 9, 84, 84), dtype=torch.uint8))
    ref = enc.conv(x)
    enc.precision = "bf16"
    y = enc.conv(x)
    assert y.dtype == torch.float32 and not torch.equal(y, ref)
    torch.testing.assert_close(y, ref, rtol=0.05, atol=0.02 * ref.abs().max().item())


def test_unknown_precision_is_a_config_error():
    with pytest.raises(ConfigError, match="unknown precision 'fp8'; valid choices: fp32, bf16"):
        agents.hp_class("sac").resolve({"precision": "fp8"})
