"""TD3 (Fujimoto et al. 2018) and DDPG as the TD3 paper re-tuned it ("OurDDPG"), over K packed seeds.

Defaults: sfujim/TD3 (the authors' code: TD3.py, OurDDPG.py, main.py). DDPG is TD3 with one Q,
no target-policy smoothing and no policy delay, which is exactly how that code differs.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
from torch import Tensor

from d2rl.agents.common import DeterministicActor, EnsembleQ, MemberNoise, adam, check_init, polyak, trunk_sranks
from d2rl.config import HParams, RunConfig
from d2rl.nets import seeded_members, set_precision


@dataclass(frozen=True)
class TD3Params(HParams):
    batch_size: int = 256
    """Minibatch size per member (sfujim/TD3 main.py: 256)."""
    lr_policy: float = 3e-4
    """Actor Adam learning rate (sfujim/TD3: 3e-4)."""
    lr_q: float = 3e-4
    """Critic Adam learning rate (sfujim/TD3: 3e-4)."""
    gamma: float = 0.99
    """Discount (sfujim/TD3)."""
    tau: float = 0.005
    """Polyak rate of both targets (sfujim/TD3)."""
    policy_noise: float = 0.2
    """Std of target-policy smoothing noise, in units of max action (TD3 paper)."""
    noise_clip: float = 0.5
    """Clip of the smoothing noise (TD3 paper)."""
    policy_delay: int = 2
    """Critic updates per actor and target update (TD3 paper)."""
    exploration_noise: float = 0.1
    """Std of Gaussian exploration noise (TD3 paper)."""
    n_q: int = 2
    """Q functions per member; the target takes their minimum (clipped double Q)."""
    buffer_size: int = 1_000_000
    """Replay capacity per member (sfujim/TD3)."""
    start_steps: int = 25_000
    """Uniform-random steps before the policy acts (sfujim/TD3 main.py: 25e3)."""
    updates_per_step: int = 1
    """Gradient updates per environment step."""
    update_during_start: bool = False
    """sfujim/TD3 main.py trains only from start_timesteps on."""
    init: str = "default"
    """Initialisation of the actor and Q trunks: nn.Linear's default, as sfujim/TD3 (no custom init).
    One of d2rl.nets.INITS."""
    precision: str = "fp32"
    """Hidden-layer matmuls: `fp32` (the paper's), or `bf16` autocast (faster on AMX CPUs and GPUs; weights,
    heads, losses and Adam stay fp32). A compute choice of ours, not the paper's."""

    def __post_init__(self) -> None:
        check_init(self.init)


@dataclass(frozen=True)
class DDPGParams(TD3Params):
    """The TD3 paper's DDPG (sfujim/TD3 OurDDPG.py): one Q, no smoothing, no delay."""

    policy_noise: float = 0.0
    noise_clip: float = 0.0
    policy_delay: int = 1
    n_q: int = 1


class TD3:
    """K packed TD3 agents (DDPG with DDPGParams)."""

    Params = TD3Params

    def __init__(self, cfg: RunConfig, obs_dim: int, act_dim: int):
        self.cfg, self.hp = cfg, self.Params.resolve(cfg.hp_dict)
        self.seeds = list(cfg.seeds)
        self.K, self.act_dim = len(self.seeds), act_dim
        self.device = torch.device(cfg.device)
        self.actor = seeded_members(
            lambda m: DeterministicActor(cfg.policy_arch, obs_dim, act_dim, cfg.policy_depth, cfg.policy_width, m,
                                         self.hp.init),
            self.seeds, salt=1,
        ).to(self.device)
        self.q = seeded_members(
            lambda m: EnsembleQ(cfg.q_arch, obs_dim + act_dim, cfg.q_depth, cfg.q_width, m, n=self.hp.n_q,
                                init=self.hp.init),
            self.seeds, salt=2,
        ).to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        for net in (self.actor, self.q, self.actor_target, self.q_target):  # targets too: the TD target
            set_precision(net, self.hp.precision)
        self.pi_opt = adam(self.actor.parameters(), self.hp.lr_policy)
        self.q_opt = adam(self.q.parameters(), self.hp.lr_q)
        self.noise = MemberNoise(self.seeds)
        self.n_updates = 0
        self._last_pi_loss = torch.zeros(self.K, device=self.device)

    @torch.no_grad()
    def act(self, obs: Tensor, explore: bool) -> Tensor:
        """Actions ``[K, A]`` for observations ``[K, obs_dim]`` (or ``[K, P, A]`` for ``[K, P, obs_dim]``)."""
        one = obs.dim() == 2
        a = self.actor(obs.unsqueeze(1) if one else obs)
        a = a.squeeze(1) if one else a
        if explore:
            a = a + self.hp.exploration_noise * self.noise.normal(*a.shape[1:]).to(self.device)
        return a.clamp(-1.0, 1.0)

    def update(self, b: dict[str, Tensor]) -> dict[str, Tensor]:
        hp = self.hp
        with torch.no_grad():
            next_act = self.actor_target(b["next_obs"])
            if hp.policy_noise > 0:
                eps = self.noise.normal(*next_act.shape[1:]).to(self.device)
                next_act = (next_act + (hp.policy_noise * eps).clamp(-hp.noise_clip, hp.noise_clip)).clamp(-1, 1)
            q_next = self.q_target(b["next_obs"], next_act).min(dim=1).values
            target = b["rew"] + hp.gamma * (1.0 - b["done"]) * q_next
        q = self.q(b["obs"], b["act"])
        q_loss = (q - target.unsqueeze(1)).pow(2).mean(-1).sum(-1)
        self.q_opt.zero_grad()
        q_loss.sum().backward()
        self.q_opt.step()

        self.n_updates += 1
        if self.n_updates % hp.policy_delay == 0:
            pi_loss = -self.q(b["obs"], self.actor(b["obs"]))[:, 0].mean(-1)  # Q1, as in TD3
            self.pi_opt.zero_grad()
            pi_loss.sum().backward(inputs=list(self.actor.parameters()))  # Q only scores: no weight gradients
            self.pi_opt.step()
            polyak(self.actor_target, self.actor, hp.tau)
            polyak(self.q_target, self.q, hp.tau)
            self._last_pi_loss = pi_loss.detach()
        return {"loss/q": q_loss.detach(), "loss/policy": self._last_pi_loss}

    def srank_metrics(self, obs: Tensor, act: Tensor) -> dict[str, list[int]]:
        pf, pw = trunk_sranks(self.actor.net, obs, list(range(self.K)))
        qf, qw = trunk_sranks(self.q.net, self.q.inputs(obs, act), [k * self.q.n for k in range(self.K)])
        return {"srank/policy_features": pf, "srank/policy_weights": pw,
                "srank/q_features": qf, "srank/q_weights": qw}

    def modules(self) -> dict[str, torch.nn.Module]:
        return {"actor": self.actor, "q": self.q, "actor_target": self.actor_target, "q_target": self.q_target}

    def state_dict(self) -> dict:
        return {
            **{k: m.state_dict() for k, m in self.modules().items()},
            "pi_opt": self.pi_opt.state_dict(), "q_opt": self.q_opt.state_dict(),
            "noise": self.noise.state(), "n_updates": self.n_updates, "last_pi_loss": self._last_pi_loss,
        }

    def load_state_dict(self, sd: dict) -> None:
        for k, m in self.modules().items():
            m.load_state_dict(sd[k])
        self.pi_opt.load_state_dict(sd["pi_opt"])
        self.q_opt.load_state_dict(sd["q_opt"])
        self.noise.load(sd["noise"])
        self.n_updates = int(sd["n_updates"])
        self._last_pi_loss = sd["last_pi_loss"]


class DDPG(TD3):
    Params = DDPGParams
