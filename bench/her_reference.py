"""An independent DDPG+HER, written from openai/baselines' her as a reference for ours on the Fetch tasks.

    python bench/her_reference.py --env FetchPush-v4 --steps 100000 --seed 0
    python bench/her_reference.py --env FetchPush-v4 --steps 100000 --seed 0 --out results/her-reference

It imports nothing from d2rl: its own episode replay, normaliser, networks and loop, so that a Fetch task our agent
(d2rl/agents/ddpg_her.py) cannot learn can be told apart from a task that this schedule cannot learn on one worker.
The schedule and settings are baselines' single-worker ones: 2 episodes per cycle (T = 50 steps), then the
normaliser learns from HER samples of those episodes, then 40 updates of 256 transitions, then one Polyak step
(0.95); 50 cycles an epoch (5,000 steps), after which 10 deterministic test episodes are scored by ``is_success``
at their last step. Nets 3 x 256 ReLU, Xavier-uniform weights and zero biases, actor tanh; Adam 1e-3 for both;
gamma 0.98, target clipped to [-1/(1-gamma), 0]; action L2 1.0; exploration noise 0.2 and random actions with
probability 0.3; relabelling "future" with k = 4; inputs clipped to 200, normalised (mean 0, std 1 before any data,
eps 0.01), clipped to 5. Both gradients are taken on the same parameters, then applied. Training starts at the
first cycle (the batch drawn with replacement from what is stored), as baselines does.

Prints one line per epoch (steps, test success, train success) and, with ``--out``, writes
``<out>/<env>-s<seed>.csv`` (columns step, test_success, train_success) when it ends.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

T, CYCLES, EPISODES, BATCHES, BATCH = 50, 50, 2, 40, 256


class Normalizer:
    """Running mean and std of each input dimension; mean 0 and std 1 until it sees data."""

    def __init__(self, dim: int, eps: float = 0.01, clip: float = 5.0):
        self.sum, self.sumsq, self.n = np.zeros(dim), np.zeros(dim), 0
        self.mean, self.std, self.eps, self.clip = np.zeros(dim), np.ones(dim), eps, clip

    def update(self, x: np.ndarray) -> None:
        x = x.reshape(-1, x.shape[-1])
        self.sum += x.sum(0)
        self.sumsq += (x ** 2).sum(0)
        self.n += len(x)
        self.mean = self.sum / self.n
        self.std = np.sqrt(np.maximum(self.eps ** 2, self.sumsq / self.n - self.mean ** 2))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return np.clip((x - self.mean) / self.std, -self.clip, self.clip)


def her_sample(buf: dict, n_eps: int, size: int, rng: np.random.Generator, reward, k: int = 4) -> dict:
    """``size`` transitions of the first ``n_eps`` stored episodes, goals relabelled with probability 1 - 1/(1+k)
    by a goal achieved later in the same episode ("future")."""
    ep, t = rng.integers(0, n_eps, size), rng.integers(0, T, size)
    out = {"o": buf["o"][ep, t], "o2": buf["o"][ep, t + 1], "u": buf["u"][ep, t], "g": buf["g"][ep, t].copy(),
           "ag2": buf["ag"][ep, t + 1]}
    her = rng.random(size) < 1.0 - 1.0 / (1.0 + k)
    future = (t + 1 + (rng.random(size) * (T - t)).astype(int))[her]
    out["g"][her] = buf["ag"][ep[her], future]
    out["r"] = reward(out["ag2"], out["g"], None).astype(np.float32)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="FetchPush-v4", help="a gymnasium-robotics Fetch id (default FetchPush-v4)")
    p.add_argument("--steps", type=int, default=100_000, help="environment steps (a multiple of 5,000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="folder for <env>-s<seed>.csv (default: print only)")
    a = p.parse_args(argv)
    epoch_steps = CYCLES * EPISODES * T
    if a.steps < epoch_steps or a.steps % epoch_steps:
        p.error(f"--steps must be a positive multiple of {epoch_steps:,} (one epoch), got {a.steps:,}")
    import gymnasium as gym
    import gymnasium_robotics
    import torch
    from torch import nn

    gym.register_envs(gymnasium_robotics)
    torch.set_num_threads(1)
    torch.manual_seed(a.seed)
    rng = np.random.default_rng(a.seed)
    try:
        envs = [gym.make(a.env) for _ in range(EPISODES)]
    except gym.error.Error as e:
        p.error(f"--env {a.env!r}: {e}")
    test_env = gym.make(a.env)
    for i, env in enumerate([*envs, test_env]):  # seeded once; later resets continue each env's own stream
        env.reset(seed=a.seed * 1000 + i)
    reward = envs[0].unwrapped.compute_reward
    sp = envs[0].observation_space.spaces
    do, dg, du = sp["observation"].shape[0], sp["desired_goal"].shape[0], envs[0].action_space.shape[0]
    gamma = 1.0 - 1.0 / T

    def mlp(i: int, o: int) -> nn.Sequential:
        layers, d = [], i
        for _ in range(3):
            layers += [nn.Linear(d, 256), nn.ReLU()]
            d = 256
        net = nn.Sequential(*layers, nn.Linear(d, o))
        for m in net:
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)
        return net

    actor, critic = mlp(do + dg, du), mlp(do + dg + du, 1)
    actor_t, critic_t = mlp(do + dg, du), mlp(do + dg + du, 1)
    actor_t.load_state_dict(actor.state_dict())
    critic_t.load_state_dict(critic.state_dict())
    pi_opt, q_opt = torch.optim.Adam(actor.parameters(), 1e-3), torch.optim.Adam(critic.parameters(), 1e-3)
    o_norm, g_norm = Normalizer(do), Normalizer(dg)

    def inputs(o: np.ndarray, g: np.ndarray) -> torch.Tensor:
        x = np.concatenate([o_norm(np.clip(o, -200, 200)), g_norm(np.clip(g, -200, 200))], -1)
        return torch.as_tensor(x, dtype=torch.float32)

    def pi(net: nn.Module, x: torch.Tensor) -> torch.Tensor:
        return torch.tanh(net(x))

    n_max = a.steps // T + 1
    buf = {"o": np.zeros((n_max, T + 1, do)), "ag": np.zeros((n_max, T + 1, dg)), "g": np.zeros((n_max, T, dg)),
           "u": np.zeros((n_max, T, du), dtype=np.float32)}
    n_eps, rows, t0 = 0, [], time.time()

    def episode(env, explore: bool) -> tuple[dict, float]:
        obs, _ = env.reset()
        ep = {"o": [obs["observation"]], "ag": [obs["achieved_goal"]], "g": [], "u": []}
        for _ in range(T):
            with torch.no_grad():
                u = pi(actor, inputs(obs["observation"][None], obs["desired_goal"][None])).numpy()[0]
            if explore:
                u = np.clip(u + 0.2 * rng.standard_normal(du), -1.0, 1.0)
                if rng.random() < 0.3:
                    u = rng.uniform(-1.0, 1.0, du)
            ep["g"].append(obs["desired_goal"])
            ep["u"].append(u)
            obs, _, _, _, info = env.step(u)
            ep["o"].append(obs["observation"])
            ep["ag"].append(obs["achieved_goal"])
        return {k: np.asarray(v) for k, v in ep.items()}, float(info["is_success"])

    for epoch in range(a.steps // epoch_steps):
        train_success = []
        for _ in range(CYCLES):
            for env in envs:
                ep, s = episode(env, explore=True)
                for key in buf:
                    buf[key][n_eps] = ep[key]
                n_eps += 1
                train_success.append(s)
            new = {k: v[n_eps - EPISODES:n_eps] for k, v in buf.items()}
            tr = her_sample(new, EPISODES, EPISODES * T, rng, reward)
            o_norm.update(np.clip(tr["o"], -200, 200))
            g_norm.update(np.clip(tr["g"], -200, 200))
            for _ in range(BATCHES):
                b = her_sample(buf, n_eps, BATCH, rng, reward)
                x, x2 = inputs(b["o"], b["g"]), inputs(b["o2"], b["g"])
                u, r = torch.as_tensor(b["u"]), torch.as_tensor(b["r"])[:, None]
                with torch.no_grad():
                    y = (r + gamma * critic_t(torch.cat([x2, pi(actor_t, x2)], -1))).clamp(-1.0 / (1.0 - gamma), 0.0)
                q_loss = (critic(torch.cat([x, u], -1)) - y).pow(2).mean()
                a_pi = pi(actor, x)
                pi_loss = -critic(torch.cat([x, a_pi], -1)).mean() + (a_pi ** 2).mean()
                q_grads = torch.autograd.grad(q_loss, list(critic.parameters()))
                pi_grads = torch.autograd.grad(pi_loss, list(actor.parameters()))
                for opt, net, grads in ((q_opt, critic, q_grads), (pi_opt, actor, pi_grads)):
                    for w, gr in zip(net.parameters(), grads):
                        w.grad = gr
                    opt.step()
            with torch.no_grad():
                for tgt, src in ((actor_t, actor), (critic_t, critic)):
                    for wt, w in zip(tgt.parameters(), src.parameters()):
                        wt.mul_(0.95).add_(0.05 * w)
        tests = [episode(test_env, explore=False)[1] for _ in range(10)]
        step = (epoch + 1) * epoch_steps
        rows.append((step, float(np.mean(tests)), float(np.mean(train_success))))
        print(f"epoch {epoch} steps {step:,} test success {rows[-1][1]:.2f} train success {rows[-1][2]:.2f} "
              f"({time.time() - t0:.0f} s)", flush=True)
    for env in [*envs, test_env]:
        env.close()
    if a.out:
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        path = out / f"{a.env}-s{a.seed}.csv"
        tmp = path.with_suffix(".tmp")
        tmp.write_text("step,test_success,train_success\n" + "".join(f"{s},{x},{y}\n" for s, x, y in rows))
        tmp.replace(path)
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
