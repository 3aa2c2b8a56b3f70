"""CURL (Laskin et al. 2020): SAC from pixels with a contrastive auxiliary loss, over K packed seeds.

Hyperparameters: the D2RL paper's CURL table (appendix); what it leaves out comes from
MishaLaskin/curl (``curl_sac.py``, ``encoder.py``, ``train.py``), the code CURL's results come from.

The structure follows that code:
- one convolutional encoder (4 conv layers, 3x3, the first stride 2; Linear -> LayerNorm -> latent)
  belongs to the critic and learns from the critic loss and the contrastive loss;
- the actor shares the encoder's conv layers but has its own Linear -> LayerNorm head, and reads the
  conv features detached: actor gradients never reach the conv layers;
- the critic target's encoder is the contrastive key (momentum) encoder, updated with tau 0.05;
- contrastive loss: logits ``z_a W z_pos^T`` between two random crops of the same stacks, cross
  entropy with the diagonal as the labels.
The actor and critic trunks are ``make_net`` trunks on the 50-d latent, so ``mlp``, ``resnet`` and
``d2rl`` apply unchanged (D2RL re-feeds the latent, plus the action for Q, to every layer).

Packed seeds: every weight has a leading member axis; the trunks run packed (``baddbmm``), the conv
layers member by member in channels-last layout (see ``PixelEncoder.conv``).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import ClassVar

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from d2rl.agents.common import EnsembleQ, GaussianActor, MemberNoise, adam, check_init, polyak, trunk_sranks
from d2rl.augment import center_crop, member_generators, random_crop
from d2rl.config import HParams, RunConfig
from d2rl.nets import PackedLinear, seeded_members, set_precision


@dataclass(frozen=True)
class CURLParams(HParams):
    batch_size: int = 128
    """Minibatch size per member (paper CURL table: 128; 512 for cheetah-run, set in the experiment files)."""
    lr_encoder: float = 3e-4
    """Adam learning rate of the encoder for the contrastive loss, and of W (paper table: 3e-4)."""
    lr_policy: float = 3e-4
    """Adam learning rate of the actor (paper table: 3e-4)."""
    lr_q: float = 3e-4
    """Adam learning rate of the critic, encoder included (paper table: 3e-4)."""
    lr_alpha: float = 1e-4
    """Adam learning rate of the temperature (paper table: 1e-4)."""
    beta1: float = 0.9
    """Adam beta1 of encoder, actor and critic (paper table: betas (0.9, 0.999))."""
    beta1_alpha: float = 0.5
    """Adam beta1 of the temperature (paper table: betas (0.5, 0.999))."""
    gamma: float = 0.99
    """Discount (paper table)."""
    tau: float = 0.01
    """Polyak rate of the target Q trunks (paper table: Q function EMA 0.01)."""
    encoder_tau: float = 0.05
    """Polyak rate of the target (key) encoder (paper table: encoder EMA 0.05)."""
    target_update_every: int = 2
    """Updates between target updates (paper table: critic target update freq 2)."""
    actor_update_every: int = 2
    """Updates between actor and temperature updates (CURL's actor_update_freq: 2)."""
    init_alpha: float = 0.1
    """Initial temperature (paper table: 0.1)."""
    target_entropy_scale: float = 1.0
    """Target entropy is -scale * |A| (CURL: -|A|)."""
    log_std_min: float = -10.0
    """Lower end of the actor's log-std, reached through tanh rescaling (CURL: -10)."""
    log_std_max: float = 2.0
    """Upper end of the actor's log-std (CURL: 2)."""
    buffer_size: int = 100_000
    """Replay capacity per member, in transitions (paper table: 100000)."""
    start_steps: int = 1_000
    """Uniform-random agent decisions before the policy acts, counted in decisions as CURL's init_steps
    (paper table: initial steps 1000; train.py counts them per agent step, so 1000 decisions are 1000 x
    action repeat environment steps)."""
    start_unit: ClassVar[str] = "decisions"
    """The unit of ``start_steps`` (the training loop converts with the action repeat; others count env steps)."""
    update_during_start: bool = False
    """Whether to update during the start steps (CURL train.py: updates begin at init_steps)."""
    updates_per_step: int = 1
    """Gradient updates per environment step (CURL train.py: 1)."""
    latent_dim: int = 50
    """Encoder output size (paper table: latent dimension 50)."""
    conv_layers: int = 4
    """Convolutional layers (paper table: 4)."""
    conv_filters: int = 32
    """Filters per convolutional layer (paper table: 32)."""
    image_size: int = 84
    """Crop size fed to the encoder; renders are 100x100 (paper table: downsampling (84, 84))."""
    encoder_tanh: bool = False
    """tanh after the LayerNorm. CURL builds its encoders with output_logits=True (no tanh); SAC-AE uses one."""
    encoder_double_step: bool = True
    """CURL steps the encoder twice after the contrastive loss (encoder_optimizer and cpc_optimizer,
    two Adam states); True reproduces that, False keeps only the optimizer over encoder and W."""
    init: str = "orthogonal"
    """Initialisation of the actor and critic trunks: orthogonal weights, zero biases, as CURL's ``weight_init``
    (curl_sac.py). One of d2rl.nets.INITS; the encoder keeps CURL's own init in any case."""
    precision: str = "fp32"
    """Convolutions and hidden layers: `fp32` (the paper's) or `bf16` autocast (AMX CPUs and GPUs run them
    several times faster; weights, heads, losses and Adam stay fp32). A compute choice of ours."""

    def __post_init__(self) -> None:
        check_init(self.init)


def _delta_orthogonal(w: Tensor) -> None:
    """CURL's conv init (Xiao et al. 2018): zero kernels with an orthogonal centre tap, gain sqrt(2)."""
    w.zero_()
    mid = w.shape[-1] // 2
    nn.init.orthogonal_(w[:, :, mid, mid], gain=nn.init.calculate_gain("relu"))


class LatentHead(nn.Module):
    """Linear -> LayerNorm (-> tanh) from conv features to the latent, per member (CURL's fc + ln)."""

    def __init__(self, in_dim: int, latent: int, members: int, tanh: bool):
        super().__init__()
        self.fc = PackedLinear(in_dim, latent, members)
        with torch.no_grad():  # CURL's weight_init: orthogonal weight, zero bias
            for k in range(members):
                w = torch.empty(latent, in_dim)
                nn.init.orthogonal_(w)
                self.fc.weight[k] = w.T
            self.fc.bias.zero_()
        self.ln_weight = nn.Parameter(torch.ones(members, 1, latent))
        self.ln_bias = nn.Parameter(torch.zeros(members, 1, latent))
        self.tanh = tanh

    def forward(self, h: Tensor) -> Tensor:  # [K, B, in] -> [K, B, latent]
        z = self.fc(h)
        z = F.layer_norm(z, z.shape[-1:]) * self.ln_weight + self.ln_bias
        return torch.tanh(z) if self.tanh else z


class PixelEncoder(nn.Module):
    """K conv stacks (CURL's PixelEncoder) and their heads: ``uint8 [K, B, C, S, S] -> [K, B, latent]``."""

    def __init__(self, channels: int, image_size: int, latent: int, layers: int, filters: int, members: int,
                 tanh: bool):
        super().__init__()
        self.members, self.layers = members, layers
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for i in range(layers):
            w = torch.empty(members, filters, channels if i == 0 else filters, 3, 3)
            for k in range(members):
                _delta_orthogonal(w[k])
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(torch.zeros(members, filters)))
        side = (image_size - 3) // 2 + 1 - 2 * (layers - 1)  # 84 -> 41 -> 39 -> 37 -> 35
        self.out_dim = filters * side * side
        self.head = LatentHead(self.out_dim, latent, members, tanh)

    precision = "fp32"
    """`bf16`: the convolutions run under bfloat16 autocast (set by CURL from its `precision`)."""

    def prepare(self, obs: Tensor) -> Tensor:
        """``uint8 [K, B, C, S, S]`` -> the conv input: float in [0, 1], ``[K, B, S, S, C]`` (channels last).

        Done once per image batch: a batch that passes two encoders (online and target) is converted once.
        """
        return obs.permute(0, 1, 3, 4, 2).contiguous().float().mul_(1.0 / 255.0)

    def conv(self, x: Tensor) -> Tensor:
        """Flattened conv features ``[K, B, out_dim]`` of a prepared batch (flattened H, W, C: channels last).

        One convolution per member and layer, so that a packed member computes what a run of its seed does
        (a grouped convolution sums its backward in another order; bench/README.md).
        """
        out = []
        with torch.autocast(x.device.type, dtype=torch.bfloat16, enabled=self.precision == "bf16"):
            for k in range(self.members):
                h = x[k].permute(0, 3, 1, 2)  # NCHW view of NHWC memory: channels-last, mkldnn's fast layout
                for i, (wt, bias) in enumerate(zip(self.weights, self.biases)):
                    h = F.conv2d(h, wt[k], bias[k], stride=2 if i == 0 else 1).relu_()
                out.append(h.permute(0, 2, 3, 1).reshape(h.shape[0], -1))
        return (out[0].unsqueeze(0) if self.members == 1 else torch.stack(out)).float()

    def forward(self, x: Tensor) -> Tensor:
        return self.head(self.conv(x))


class CURLActor(GaussianActor):
    """CURL's actor: its own latent head on the (detached) conv features, then the squashed Gaussian of SAC
    with the log-std squashed into [min, max] by tanh as CURL does."""

    def __init__(self, arch: str, conv_dim: int, latent: int, act_dim: int, depth: int, width: int,
                 members: int, hp: CURLParams):
        head = LatentHead(conv_dim, latent, members, hp.encoder_tanh)  # drawn before the trunk, as always
        super().__init__(arch, latent, act_dim, depth, width, members, hp.init, (hp.log_std_min, hp.log_std_max),
                         tanh_log_std=True)
        self.head = head


class Bilinear(nn.Module):
    """CURL's W: logits ``z_a W z_pos^T`` per member; initialised U(0, 1) as CURL's ``torch.rand``."""

    def __init__(self, latent: int, members: int):
        super().__init__()
        self.W = nn.Parameter(torch.rand(members, latent, latent))

    def forward(self, z_a: Tensor, z_pos: Tensor) -> Tensor:  # [K, B, d] x [K, B, d] -> [K, B, B]
        return torch.bmm(z_a, torch.bmm(self.W, z_pos.transpose(1, 2)))


class CURL:
    """K packed CURL agents: encoder, actor, twin Q, their targets, W and temperature per member."""

    Params = CURLParams

    def __init__(self, cfg: RunConfig, obs_shape: tuple[int, int, int], act_dim: int):
        self.cfg, self.hp = cfg, CURLParams.resolve(cfg.hp_dict)
        hp = self.hp
        self.seeds = list(cfg.seeds)
        self.K, self.act_dim = len(self.seeds), act_dim
        self.device = torch.device(cfg.device)
        channels = obs_shape[0]
        self.encoder = seeded_members(
            lambda m: PixelEncoder(channels, hp.image_size, hp.latent_dim, hp.conv_layers, hp.conv_filters, m,
                                   hp.encoder_tanh),
            self.seeds, salt=3,
        ).to(self.device)
        conv_dim = self.encoder.out_dim
        self.actor = seeded_members(
            lambda m: CURLActor(cfg.policy_arch, conv_dim, hp.latent_dim, act_dim, cfg.policy_depth,
                                cfg.policy_width, m, hp),
            self.seeds, salt=1,
        ).to(self.device)
        self.q = seeded_members(
            lambda m: EnsembleQ(cfg.q_arch, hp.latent_dim + act_dim, cfg.q_depth, cfg.q_width, m, n=2, init=hp.init),
            self.seeds, salt=2,
        ).to(self.device)
        self.curl = seeded_members(lambda m: Bilinear(hp.latent_dim, m), self.seeds, salt=4).to(self.device)
        self.encoder_target = copy.deepcopy(self.encoder).requires_grad_(False)
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.log_alpha = torch.full((self.K,), math.log(hp.init_alpha), device=self.device, requires_grad=True)
        self.target_entropy = -hp.target_entropy_scale * act_dim

        betas = (hp.beta1, 0.999)
        self.q_opt = adam([*self.q.parameters(), *self.encoder.parameters()], hp.lr_q, betas)
        self.pi_opt = adam(self.actor.parameters(), hp.lr_policy, betas)
        self.alpha_opt = adam([self.log_alpha], hp.lr_alpha, (hp.beta1_alpha, 0.999))
        self.cpc_opt = adam([*self.curl.parameters(), *self.encoder.parameters()], hp.lr_encoder, betas)
        self.enc_opt = adam(self.encoder.parameters(), hp.lr_encoder, betas) if hp.encoder_double_step else None
        self.noise = MemberNoise(self.seeds)
        self.crops = member_generators(self.seeds, salt=11)
        for net in self.modules().values():
            set_precision(net, hp.precision)
            for enc in net.modules():
                if isinstance(enc, PixelEncoder):
                    enc.precision = hp.precision
        self.n_updates = 0
        zeros = torch.zeros(self.K, device=self.device)
        self._last_actor = {"loss/policy": zeros, "loss/alpha": zeros, "entropy": zeros}

    # ---- acting --------------------------------------------------------------------------------
    def _actor_latent(self, x: Tensor) -> Tensor:
        """The actor's latent of a prepared batch (its own head on the shared conv layers)."""
        return self.actor.head(self.encoder.conv(x))

    @torch.no_grad()
    def act(self, obs: Tensor, explore: bool) -> Tensor:
        """Actions ``[K, A]`` for rendered stacks ``uint8 [K, C, 100, 100]`` (centre crop, as CURL acts)."""
        z = self._actor_latent(self.encoder.prepare(center_crop(obs, self.hp.image_size).unsqueeze(1)))
        if not explore:
            return self.actor(z).squeeze(1)
        eps = self.noise.normal(1, self.act_dim).to(self.device)
        return self.actor.sample(z, eps)[0].squeeze(1)

    # ---- learning ------------------------------------------------------------------------------
    def update(self, b: dict[str, Tensor]) -> dict[str, Tensor]:
        """One CURL step per member on its own batch ``[K, B, ...]``, in CURL's order:
        critic (and encoder), actor and temperature (every 2), targets (every 2), contrastive loss."""
        hp, K = self.hp, self.K
        n_batch = b["obs"].shape[1]
        prep = lambda x: self.encoder.prepare(random_crop(x, hp.image_size, self.crops))
        obs, next_obs = prep(b["obs"]), prep(b["next_obs"])
        pos = prep(b["obs"])  # the positive: another crop of the same stacks
        eps = self.noise.normal(2, n_batch, self.act_dim).to(self.device)
        alpha = self.log_alpha.detach().exp()

        # ---- critic: Q and encoder ---------------------------------------------------------------
        with torch.no_grad():
            next_act, next_logp = self.actor.sample(self._actor_latent(next_obs), eps[:, 0])
            q_next = self.q_target(self.encoder_target(next_obs), next_act).min(dim=1).values
            target = b["rew"] + hp.gamma * (1.0 - b["done"]) * (q_next - alpha[:, None] * next_logp)
        q = self.q(self.encoder(obs), b["act"])
        q_loss = (q - target.unsqueeze(1)).pow(2).mean(-1).sum(-1)  # per member: MSE(Q1) + MSE(Q2)
        self.q_opt.zero_grad()
        q_loss.sum().backward()
        self.q_opt.step()

        # One conv pass on obs serves the actor (detached) and the contrastive anchor (with gradient):
        # the actor and target updates in between change no conv weight, so CURL's two passes agree.
        h = self.encoder.conv(obs)

        # ---- actor and temperature, on detached conv features ---------------------------------------
        if self.n_updates % hp.actor_update_every == 0:
            h_d = h.detach()
            with torch.no_grad():
                z_q = self.encoder.head(h_d)
            act, logp = self.actor.sample(self.actor.head(h_d), eps[:, 1])
            q_pi = self.q(z_q, act).min(dim=1).values
            pi_loss = (alpha[:, None] * logp - q_pi).mean(-1)
            self.pi_opt.zero_grad()
            pi_loss.sum().backward(inputs=list(self.actor.parameters()))  # Q only scores: no weight gradients
            self.pi_opt.step()
            # CURL: alpha * (-log pi - target entropy), gradient through alpha (not log alpha)
            alpha_loss = (self.log_alpha.exp()[:, None] * (-logp.detach() - self.target_entropy)).mean(-1)
            self.alpha_opt.zero_grad()
            alpha_loss.sum().backward()
            self.alpha_opt.step()
            self._last_actor = {"loss/policy": pi_loss.detach(), "loss/alpha": alpha_loss.detach(),
                                "entropy": -logp.detach().mean(-1)}

        if self.n_updates % hp.target_update_every == 0:
            polyak(self.q_target, self.q, hp.tau)
            polyak(self.encoder_target, self.encoder, hp.encoder_tau)

        # ---- contrastive loss: encoder and W --------------------------------------------------------
        z_a = self.encoder.head(h)
        with torch.no_grad():
            z_pos = self.encoder_target(pos)
        logits = self.curl(z_a, z_pos)
        labels = torch.arange(n_batch, device=self.device).repeat(K)
        curl_loss = F.cross_entropy(logits.reshape(K * n_batch, n_batch), labels, reduction="none")
        curl_loss = curl_loss.view(K, n_batch).mean(-1)
        self.cpc_opt.zero_grad()
        curl_loss.sum().backward()
        if self.enc_opt is not None:
            self.enc_opt.step()
        self.cpc_opt.step()

        self.n_updates += 1
        return {"loss/q": q_loss.detach(), **self._last_actor, "alpha": alpha, "loss/curl": curl_loss.detach()}

    # ---- diagnostics and checkpoints -----------------------------------------------------------
    @torch.no_grad()
    def srank_metrics(self, obs: Tensor, act: Tensor, chunk: int = 256) -> dict[str, list[int]]:
        """srank of the actor and Q trunks on encoded (centre-cropped) observations ``[K, N, C, H, W]``."""
        z_pi, z_q = [], []
        for i in range(0, obs.shape[1], chunk):
            h = self.encoder.conv(self.encoder.prepare(center_crop(obs[:, i : i + chunk], self.hp.image_size)))
            z_pi.append(self.actor.head(h))
            z_q.append(self.encoder.head(h))
        z_pi, z_q = torch.cat(z_pi, 1), torch.cat(z_q, 1)
        pf, pw = trunk_sranks(self.actor.net, z_pi, list(range(self.K)))
        qf, qw = trunk_sranks(self.q.net, self.q.inputs(z_q, act), [k * self.q.n for k in range(self.K)])
        return {"srank/policy_features": pf, "srank/policy_weights": pw,
                "srank/q_features": qf, "srank/q_weights": qw}

    def modules(self) -> dict[str, nn.Module]:
        return {"encoder": self.encoder, "actor": self.actor, "q": self.q, "curl": self.curl,
                "encoder_target": self.encoder_target, "q_target": self.q_target}

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        opts = {"q_opt": self.q_opt, "pi_opt": self.pi_opt, "alpha_opt": self.alpha_opt, "cpc_opt": self.cpc_opt}
        return opts | ({"enc_opt": self.enc_opt} if self.enc_opt is not None else {})

    def state_dict(self) -> dict:
        return {
            **{k: m.state_dict() for k, m in self.modules().items()},
            **{k: o.state_dict() for k, o in self._optimizers().items()},
            "log_alpha": self.log_alpha.detach().clone(), "noise": self.noise.state(),
            "crops": [g.get_state() for g in self.crops], "n_updates": self.n_updates,
            "last_actor": dict(self._last_actor),
        }

    def load_state_dict(self, sd: dict) -> None:
        for k, m in self.modules().items():
            m.load_state_dict(sd[k])
        for k, o in self._optimizers().items():
            o.load_state_dict(sd[k])
        with torch.no_grad():
            self.log_alpha.copy_(sd["log_alpha"])
        self.noise.load(sd["noise"])
        for g, s in zip(self.crops, sd["crops"]):
            g.set_state(s)
        self.n_updates = int(sd["n_updates"])
        self._last_actor = {k: v.to(self.device) for k, v in sd["last_actor"].items()}
