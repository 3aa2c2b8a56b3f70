"""Do our SAC and TD3 learn as well as a standard implementation? Ours against Stable-Baselines3, same protocol.

    python bench/fidelity_sb3.py                      # SAC, HalfCheetah-v5 and Hopper-v5, 5 seeds, 50k steps
    python bench/fidelity_sb3.py --algo td3 --jobs 2  # TD3, HalfCheetah, Hopper, Walker2d; two runs at a time
    python bench/fidelity_sb3.py --envs dmc:walker-walk,dmc:cheetah-run --start-steps 1000
                                                      # SAC on DM Control (Table 1's tasks), SB3 on its own adapter
    python bench/fidelity_sb3.py --report-only        # rebuild the report from the saved curves
    python bench/fidelity_sb3.py --arch d2rl --depth 4 --envs HalfCheetah-v5 --seeds 0-2 --steps 15000 \
        --start-steps 5000 --jobs 2                   # our SAC-D2RL against SB3's SAC with d2rl.sb3.SACPolicy

SAC, both sides: MLP 2 x 256, batch 256, gamma 0.99, tau 0.005, initial temperature 0.1 (SB3's default
starts at 1.0), target entropy -|A|, replay 1e6, `--start-steps` uniform-random steps with no
updates during them (SB3's learning_starts does both), then one update per step; evaluation every
`--eval-every` steps with 10 deterministic episodes on the same seeded evaluation environments
(d2rl.train.eval_seed), scored by the same `d2rl.train.evaluate`. One difference SB3 cannot drop:
it uses one learning rate for actor, critic and temperature (3e-4), where ours uses 1e-4 for the
temperature (the paper's table); the report lists SB3's defaults beside the settings used.

TD3, both sides at the TD3 authors' reference defaults (sfujim/TD3 main.py, which our TD3Params
follow): MLP 2 x 256, learning rate 3e-4 for actor and critic, batch 256, gamma 0.99, tau 0.005,
Gaussian exploration noise 0.1 x max action, target smoothing noise 0.2 clipped at 0.5, actor and
targets updated every 2nd critic update. SB3's own TD3 defaults differ (learning rate 1e-3, net_arch
[400, 300], no exploration noise unless given); the report lists them. The reference's 25,000 random
steps are replaced by the same `--start-steps` on both sides, since 25,000 of 50,000 would leave
half the budget unlearned. SB3's `_sample_action` adds its exploration noise to the uniform-random warm-up
actions too (then clips); ours and the reference do not, so SB3 runs here as a subclass without that noise
(`_sb3_td3`). `--sb3-warmup-noise` keeps SB3's own warm-up: the TD3 runs committed before that subclass had it.

DM Control (`--envs dmc:<domain>-<task>,...`): ours trains on our wrapper (d2rl.envs.dmc), SB3 on `DMCGym`, a
plain Gymnasium adapter over `dm_control.suite` written here so that the check shares no environment code with
the library; each side is evaluated on its own envs built with the same evaluation seeds. The settings are
Table 1's for SAC from states (the paper's: batch 256, learning rates 3e-4, temperature 1e-4, initial
temperature 0.1; a 1,000-step random start), width 256.

`--arch`/`--depth` other than mlp/2 put the same architecture on both sides: ours through `RunConfig`'s
policy and Q trunks, SB3's through d2rl.sb3's policies (`policy_kwargs=dict(arch, depth, width, init)`, init
our agent's scheme: Xavier for SAC), so the check covers our D2RL agent, not only our MLP one. SB3's SAC
keeps its log-std clamp [-20, 2] (ours: the paper's [-5, 2]). Report: `<out>/<arch>-<depth>/`.

Each finished run is saved as its own CSV under `<out>/curves/` before the next starts, so a run cut
off resumes by skipping what is there. The report (`<out>/README.md`, `<out>/curves.png`) gives the
final return per implementation (mean ± SD over seeds) and rliable's probability of improvement
P(ours > SB3) with its 95% studentized-permutation interval (analysis.stats, seeded, so a rebuilt report
repeats its numbers), per environment and over both. `--fresh-seeds` adds the same table and verdict on a
subset of the seeds alone: the seeds added after a verdict on the first ones was read, untouched by that look.
The report's "differences left" are computed (`differences`), never typed in: each side's settings are described
from what this script configures (`our_settings`, `sb3_settings`) and a setting is listed only where the two
descriptions differ.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OURS, SB3 = "d2rl", "sb3"
SB3_DEFAULTS = {
    "sac": "learning_rate 3e-4 (one for actor, critic and temperature), ent_coef 'auto' (initial 1.0), "
           "learning_starts 100, batch 256, tau 0.005, gamma 0.99, buffer 1e6, net_arch [256, 256]",
    "td3": "learning_rate 1e-3, learning_starts 100, batch 256, tau 0.005, gamma 0.99, buffer 1e6, net_arch "
           "[400, 300], action_noise None (no exploration noise), policy_delay 2, target_policy_noise 0.2, "
           "target_noise_clip 0.5",
}
SB3_AS_OURS = {
    "sac": "learning_rate 3e-4, ent_coef auto_0.1, learning_starts {start}, batch 256, tau 0.005, gamma 0.99",
    "td3": "learning_rate 3e-4, learning_starts {start}, batch 256, tau 0.005, gamma 0.99, net_arch [256, 256], "
           "action_noise NormalActionNoise(0, 0.1), policy_delay 2, target_policy_noise 0.2, target_noise_clip 0.5",
}
OUT = {"sac": ROOT / "results" / "evidence" / "fidelity-sb3",  # SAC's report predates --algo: same folder
       "td3": ROOT / "results" / "evidence" / "fidelity-sb3-td3"}
DMC_OUT = {"sac": ROOT / "results" / "evidence" / "fidelity-sb3-dmc"}
DEFAULT_ENVS = {"sac": "HalfCheetah-v5,Hopper-v5", "td3": "HalfCheetah-v5,Hopper-v5,Walker2d-v5"}
NOTES = {
    "temperature learning rate": "SB3 has one learning rate for actor, critic and temperature; ours is the paper's "
                                 "table",
    "log-std clamp": "ours the paper's listing",
    "tanh log-prob correction": "SB3's epsilon keeps the log finite where tanh saturates; ours is exact there",
    "update order": "SB3 then scores the actor's actions with the updated critic",
    "environment code": "the same tasks, seeds, rewards and 1,000-step time limit, which both treat as a truncation",
}
"""Why a listed difference exists or what it means, appended to its line in the report."""
INIT_NAMES = {"xavier": "Xavier-uniform weights and zero biases", "default": "PyTorch's nn.Linear default"}
WARMUP_NOISE_NONE = "none (uniform random actions as drawn)"


def family_id(env: str) -> str:
    """``dmc:walker-walk`` as given; a bare name is a Gymnasium id (``HalfCheetah-v5`` -> ``gym:HalfCheetah-v5``)."""
    return env if ":" in env else f"gym:{env}"


def is_dmc(env: str) -> bool:
    return family_id(env).startswith("dmc:")


class DMCGym(gym.Env):
    """A plain Gymnasium env over ``dm_control.suite.load(domain, task)``: observations are the time step's arrays
    flattened in dm_control's own key order, episodes end by truncation at the task's time limit. Built here, not
    from d2rl.envs, so that SB3's side of the check runs on code the library does not share."""

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, task_id: str, seed: int) -> None:
        from dm_control import suite

        domain, task = task_id.split("-", 1)
        self._env = suite.load(domain, task, task_kwargs={"random": seed})
        spec = self._env.action_spec()
        self.action_space = gym.spaces.Box(spec.minimum.astype(np.float32), spec.maximum.astype(np.float32),
                                           dtype=np.float32)
        n = sum(int(np.prod(v.shape)) for v in self._env.observation_spec().values())
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)

    @staticmethod
    def _flat(ts) -> np.ndarray:
        return np.concatenate([np.asarray(v, dtype=np.float32).ravel() for v in ts.observation.values()])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:  # a new seed restarts the task's random stream
            self._env.task._random = np.random.RandomState(seed)
        return self._flat(self._env.reset()), {}

    def step(self, action):
        ts = self._env.step(np.asarray(action, dtype=np.float64))
        return self._flat(ts), float(ts.reward or 0.0), False, ts.last(), {}

    def close(self) -> None:
        self._env.close()


def _on_dmcgym(env: str, side: str) -> bool:
    """SB3's side of a DM Control check runs on `DMCGym`; everything else on d2rl.envs."""
    return side == SB3 and is_dmc(env)


def _env_code(env: str, side: str) -> str:
    """Which code one side's environments come from (`_make`), in the report's words."""
    if _on_dmcgym(env, side):
        return "DMCGym here (dm_control's own key order)"
    return "d2rl.envs.dmc (observation keys in sorted order)" if is_dmc(env) else "d2rl.envs (Gymnasium)"


def _make(env: str, seed: int, side: str):
    """The env one side trains or evaluates on: ours through d2rl.envs; SB3's on DM Control through DMCGym."""
    if _on_dmcgym(env, side):
        return DMCGym(family_id(env).split(":", 1)[1], seed)
    from d2rl import envs

    return envs.make(family_id(env), seed=seed)


def _file(env: str) -> str:
    return env.replace(":", "-")


def _settings(a: argparse.Namespace) -> dict:
    return {"algo": a.algo, "steps": a.steps, "start_steps": a.start_steps, "eval_every": a.eval_every,
            "eval_episodes": 10, "width": 256, "batch_size": 256, "arch": a.arch, "depth": a.depth,
            "sb3_warmup_noise": a.sb3_warmup_noise}


def _sb3_is_mlp(s: dict) -> bool:
    """MLP 2 x W: SB3's own MlpPolicy (net_arch); any other trunk: d2rl.sb3's policy of that architecture."""
    return s["arch"] == "mlp" and s["depth"] == 2


def _net_name(arch: str, depth: int, width: int) -> str:
    return f"{'MLP' if arch == 'mlp' else arch.upper() if arch == 'd2rl' else arch} {depth} x {width}"


def _net(a: argparse.Namespace) -> str:
    return _net_name(a.arch, a.depth, 256)


def default_out(a: argparse.Namespace) -> Path:
    """The report folder when `--out` is not given: one per algorithm and suite, a subfolder per non-MLP trunk."""
    dmc = all(is_dmc(e) for e in a.envs.split(","))
    base = DMC_OUT[a.algo] if dmc else OUT[a.algo]
    return base / ("" if (a.arch, a.depth) == ("mlp", 2) else f"{a.arch}-{a.depth}")


def _command(a: argparse.Namespace, out: Path) -> str:
    """The command that made the curves: every setting away from its default, in the parser's order, and the
    folder when it is not the default one (a report elsewhere must say where its command writes)."""
    flags = [("--algo", a.algo, "sac"), ("--arch", a.arch, "mlp"), ("--depth", a.depth, 2),
             ("--envs", a.envs, DEFAULT_ENVS[a.algo]), ("--seeds", a.seeds, "0-4"), ("--steps", a.steps, 50_000),
             ("--start-steps", a.start_steps, 10_000), ("--eval-every", a.eval_every, 5_000)]
    return " ".join(["python bench/fidelity_sb3.py", *(f"{f} {v}" for f, v, d in flags if v != d),
                     *(["--no-pack"] if a.no_pack else []), *(["--sb3-warmup-noise"] if a.sb3_warmup_noise else []),
                     *([f"--fresh-seeds {a.fresh_seeds}"] if a.fresh_seeds else []),
                     *([f"--out {_shown(out)}"] if out.resolve() != default_out(a).resolve() else [])])


def _shown(path: Path) -> str:
    """A path inside the repository relative to its root (what a user's clone has), any other as given."""
    return str(path.resolve().relative_to(ROOT)) if path.resolve().is_relative_to(ROOT) else str(path)


def _our_hp(s: dict) -> dict[str, Any]:
    """Our agent's hyperparameters away from its defaults: SB3's learning_starts (random steps, no updates)."""
    return {"start_steps": s["start_steps"], "update_during_start": False, "batch_size": s["batch_size"]}


def run_ours(env: str, seeds: list[int], s: dict) -> list[tuple]:
    """Our SAC or TD3 (default hyperparameters otherwise), seeds packed: rows (impl, env, seed, step, return)."""
    import torch

    torch.set_num_threads(1)
    from d2rl.config import RunConfig
    from d2rl.tracking import MemorySink
    from d2rl.train import train

    cfg = RunConfig(algo=s["algo"], env=family_id(env), seeds=tuple(seeds), steps=s["steps"],
                    eval_every=s["eval_every"],
                    eval_episodes=s["eval_episodes"], policy_arch=s["arch"], q_arch=s["arch"], policy_depth=s["depth"],
                    q_depth=s["depth"], policy_width=s["width"], q_width=s["width"]).replace(
        hp=_our_hp(s))
    sink = MemorySink()
    train(cfg, sink, progress=False)
    return [(OURS, env, seed, step, value) for k, seed in enumerate(seeds) for step, value in sink.curve(k)]


class _SB3Policy:
    """Our evaluation's agent interface over an SB3 model: deterministic actions for [K=1, P, obs] batches."""

    def __init__(self, model) -> None:
        self.model = model

    def act(self, obs, explore: bool):
        import torch

        x = obs.numpy()
        a, _ = self.model.predict(x.reshape(-1, x.shape[-1]), deterministic=not explore)
        return torch.as_tensor(a, dtype=torch.float32).reshape(*x.shape[:-1], -1)


def _sb3_td3(warmup_noise: bool) -> type:
    """SB3's TD3 as shipped (``warmup_noise``), or a subclass whose uniform-random warm-up actions get no
    exploration noise, as ours and sfujim/TD3 main.py: SB3's `_sample_action` adds `action_noise` to them too."""
    from stable_baselines3 import TD3

    if warmup_noise:
        return TD3

    class QuietWarmupTD3(TD3):
        def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1):
            warmup = self.num_timesteps < learning_starts  # SB3's own test for the warm-up phase
            return super()._sample_action(learning_starts, None if warmup else action_noise, n_envs)

    return QuietWarmupTD3


def _sb3_config(s: dict, act_dim: int) -> tuple[type, Any, dict[str, Any]]:
    """SB3's algorithm class, policy and keyword arguments, configured as ours (module docstring)."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.noise import NormalActionNoise

    if _sb3_is_mlp(s):
        policy, policy_kwargs = "MlpPolicy", {"net_arch": [s["width"], s["width"]]}
    else:
        from d2rl import sb3
        from d2rl.agents import hp_class

        init = hp_class(s["algo"])().init  # our agent's initialisation scheme, on SB3's side too
        policy = sb3.SACPolicy if s["algo"] == "sac" else sb3.TD3Policy
        policy_kwargs = {"arch": s["arch"], "depth": s["depth"], "width": s["width"], "init": init}
    common = {"learning_rate": 3e-4, "buffer_size": 1_000_000, "learning_starts": s["start_steps"],
              "batch_size": s["batch_size"], "tau": 0.005, "gamma": 0.99, "train_freq": 1, "gradient_steps": 1,
              "policy_kwargs": policy_kwargs, "device": "cpu", "verbose": 0}
    if s["algo"] == "sac":
        return SAC, policy, {**common, "ent_coef": "auto_0.1", "target_entropy": "auto"}
    # SB3 adds the noise to actions scaled to [-1, 1]: units of max action
    noise = NormalActionNoise(np.zeros(act_dim), 0.1 * np.ones(act_dim))
    return _sb3_td3(s["sb3_warmup_noise"]), policy, {**common, "action_noise": noise, "policy_delay": 2,
                                                      "target_policy_noise": 0.2, "target_noise_clip": 0.5}


def _sb3_model(train_env, seed: int, s: dict):
    """SB3's SAC or TD3 configured as ours, on `train_env`."""
    from stable_baselines3.common.logger import Logger

    cls, policy, kwargs = _sb3_config(s, train_env.action_space.shape[-1])
    model = cls(policy, train_env, seed=seed, **kwargs)
    model.set_logger(Logger(None, []))  # SB3's default makes an empty /tmp/SB3-<date> folder per learn()
    return model


def _lr(x: float) -> str:
    return f"{x:.0e}".replace("e-0", "e-")


def _target_entropy(scale: float) -> str:
    return "-|A|" if scale == 1 else f"-{scale:g} x |A|"


def _warmup(start: int, updates: bool) -> str:
    return f"{start:,} uniform-random steps, " + ("updates during them" if updates else "no updates during them")


def our_settings(s: dict, env: str) -> dict[str, str]:
    """What our side runs, read from our agent's hyperparameters as this script sets them (`_our_hp`) and from
    d2rl's code: one short value per setting, in the same words as `sb3_settings` so equal settings compare equal."""
    from d2rl.agents import hp_class
    from d2rl.agents.common import LOG_STD_MAX, LOG_STD_MIN

    hp = hp_class(s["algo"]).resolve(_our_hp(s))
    out = {"network": _net_name(s["arch"], s["depth"], s["width"]), "initialisation": INIT_NAMES[hp.init],
           "batch size": str(hp.batch_size), "discount": f"{hp.gamma:g}", "replay": f"{hp.buffer_size:,}",
           "random start": _warmup(hp.start_steps, hp.update_during_start),
           "exploration noise during the random start": WARMUP_NOISE_NONE,  # d2rl.train.choose_actions
           "actor learning rate": _lr(hp.lr_policy), "critic learning rate": _lr(hp.lr_q)}
    if s["algo"] == "sac":
        out |= {"temperature learning rate": _lr(hp.lr_alpha), "initial temperature": f"{hp.init_alpha:g}",
                "target entropy": _target_entropy(hp.target_entropy_scale),
                "target update": f"Polyak tau {hp.tau:g} every {hp.target_update_every} update(s)",
                "log-std clamp": f"[{LOG_STD_MIN:g}, {LOG_STD_MAX:g}]",
                # d2rl.agents.common.GaussianActor.sample: 2 (log 2 - u - softplus(-2u)), no epsilon
                "tanh log-prob correction": "exact log(1 - tanh(u)^2)",
                "update order": "the actor's actions sampled after the critic step"}
    else:
        out |= {"exploration noise": f"Gaussian {hp.exploration_noise:g} x max action, clipped",
                "target policy smoothing": f"{hp.policy_noise:g} x max action, clipped at {hp.noise_clip:g}",
                "target update": f"Polyak tau {hp.tau:g}, actor and targets every {hp.policy_delay} critic updates"}
    return out | {"environment code": _env_code(env, OURS)}


def sb3_settings(s: dict, env: str) -> dict[str, str]:
    """What SB3's side runs, read from the class and keyword arguments `_sb3_config` gives it and, where this
    script sets nothing, from SB3's own defaults and code, in `our_settings`' words."""
    import inspect

    from stable_baselines3.common.distributions import SquashedDiagGaussianDistribution
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
    from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN

    cls, _, kw = _sb3_config(s, 1)
    defaults = {k: v.default for k, v in inspect.signature(cls.__init__).parameters.items()}
    pk = kw["policy_kwargs"]
    net = (_net_name("mlp", len(pk["net_arch"]), pk["net_arch"][0]) if "net_arch" in pk
           else _net_name(pk["arch"], pk["depth"], pk["width"]))
    noise = kw.get("action_noise")
    noisy_warmup = noise is not None and cls._sample_action is OffPolicyAlgorithm._sample_action
    out = {"network": net, "initialisation": INIT_NAMES[pk.get("init", "default")],  # SB3's MLPs: nn.Linear's
           "batch size": str(kw["batch_size"]), "discount": f"{kw['gamma']:g}", "replay": f"{kw['buffer_size']:,}",
           "random start": _warmup(kw["learning_starts"], False),  # SB3 trains once num_timesteps > learning_starts
           "exploration noise during the random start": (
               f"Gaussian {noise._sigma[0]:g} x max action added, then clipped" if noisy_warmup else WARMUP_NOISE_NONE),
           "actor learning rate": _lr(kw["learning_rate"]), "critic learning rate": _lr(kw["learning_rate"])}
    if s["algo"] == "sac":
        ent = kw["ent_coef"]
        eps = inspect.signature(SquashedDiagGaussianDistribution.__init__).parameters["epsilon"].default
        out |= {"temperature learning rate": _lr(kw["learning_rate"]),
                "initial temperature": f"{float(ent.split('_')[1]) if '_' in ent else 1.0:g}",
                "target entropy": "-|A|" if kw["target_entropy"] == "auto" else str(kw["target_entropy"]),
                "target update": f"Polyak tau {kw['tau']:g} every "
                                 f"{kw.get('target_update_interval', defaults['target_update_interval'])} update(s)",
                "log-std clamp": f"[{LOG_STD_MIN:g}, {LOG_STD_MAX:g}]",
                "tanh log-prob correction": f"log(1 - tanh(u)^2 + {eps:g})",
                "update order": "the actor's actions sampled before the critic step, after the temperature step"}
    else:
        out |= {"exploration noise": f"Gaussian {noise._sigma[0]:g} x max action, clipped",  # SB3's sigma is private
                "target policy smoothing": f"{kw['target_policy_noise']:g} x max action, clipped at "
                                           f"{kw['target_noise_clip']:g}",
                "target update": f"Polyak tau {kw['tau']:g}, actor and targets every {kw['policy_delay']} critic "
                                 "updates"}
    return out | {"environment code": _env_code(env, SB3)}


def differences(ours: dict[str, str], theirs: dict[str, str]) -> tuple[list[str], list[str]]:
    """The report's lines for each setting whose two values differ (with its note), and the names of those that
    match: a setting both sides share can never be listed as a difference."""
    keys = [k for k in ours if k in theirs]
    differ = [f"{k}: ours {ours[k]}, SB3 {theirs[k]}" + (f" ({NOTES[k]})" if k in NOTES else "")
              for k in keys if ours[k] != theirs[k]]
    return differ, [k for k in keys if ours[k] == theirs[k]]


def run_sb3(env: str, seed: int, s: dict) -> list[tuple]:
    """SB3's SAC or TD3 for one seed, evaluated by our `evaluate` on our seeded evaluation envs."""
    import torch

    torch.set_num_threads(1)
    from stable_baselines3.common.callbacks import BaseCallback

    from d2rl.train import eval_seed, evaluate

    rows: list[tuple] = []
    eval_envs = [[_make(env, eval_seed(seed, e), SB3) for e in range(s["eval_episodes"])]]

    class Eval(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % s["eval_every"] == 0:
                mean, *_ = evaluate(_SB3Policy(self.model), eval_envs, s["eval_episodes"], torch.device("cpu"))
                rows.append((SB3, env, seed, int(self.num_timesteps), float(mean[0])))
            return True

    train_env = _make(env, seed, SB3)
    model = _sb3_model(train_env, seed, s)
    model.learn(total_timesteps=s["steps"], callback=Eval())
    for row in eval_envs[0]:
        row.close()
    train_env.close()
    return rows


def _job(kind: str, env: str, seeds: list[int], s: dict, path: str) -> str:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    t0 = time.time()
    rows = run_ours(env, seeds, s) if kind == OURS else run_sb3(env, seeds[0], s)
    import pandas as pd

    df = pd.DataFrame(rows, columns=["impl", "env", "seed", "step", "return"])
    tmp = Path(path).with_suffix(".tmp")
    df.to_csv(tmp, index=False)
    tmp.replace(path)  # a finished run only: a killed one leaves nothing half-written
    return f"{Path(path).name}: {time.time() - t0:.0f} s"


SHIFTS = tuple(np.arange(0.25, 4.01, 0.25))
"""Gaps between the two sides' means, in units of the seed-to-seed SD, that `detectable_shift` tries."""
POWER, TRIALS = 0.8, 200


def detectable_shift(n: int, envs: int, trials: int = TRIALS, power: float = POWER, seed: int = 0) -> float | None:
    """The smallest gap (in seed-to-seed SDs, the same in every env) at which the report's test, the 95% interval
    of P(ours > SB3) lying below 0.5, calls ours worse in at least ``power`` of ``trials`` simulated samples of
    ``n`` normal final returns per side and env; None if no gap in `SHIFTS` reaches it."""
    from analysis.stats import poi_interval

    rng = np.random.default_rng(seed)
    for d in SHIFTS:
        worse = 0
        for _ in range(trials):
            ours = [rng.normal(0.0, 1.0, n) for _ in range(envs)]
            sb3 = [rng.normal(d, 1.0, n) for _ in range(envs)]
            worse += poi_interval(ours, sb3, reps=500).hi < 0.5
        if worse >= power * trials:
            return float(d)
    return None


def _mean_sd(v: np.ndarray) -> str:
    """Mean ± sample SD of final returns; a single seed has no SD, so it says so instead of printing nan."""
    return f"{v.mean():.0f} ± {v.std(ddof=1):.0f}" if len(v) > 1 else f"{v.mean():.0f} (1 seed)"


TABLE_HEAD = "| env | d2rl (mean ± SD) | SB3 (mean ± SD) | seeds | P(d2rl > SB3) [95% CI] |"


def verdict_table(final, envs_: list[str]) -> tuple[list[str], int, str]:
    """The report's table rows (each env, then all of them together) on the final returns in ``final`` (a frame of
    impl, env, seed, return), the fewest seeds a side, and the verdict on them all: what `report` prints for
    every seed, and again for `--fresh-seeds` alone."""
    from analysis.stats import MIN_SEEDS, poi_interval

    rows = []
    for env in envs_ + ["both"]:
        sel = final if env == "both" else final[final["env"] == env]
        cols = envs_ if env == "both" else [env]
        x = {impl: [sel[(sel["impl"] == impl) & (sel["env"] == e)]["return"].to_numpy() for e in cols]
             for impl in (OURS, SB3)}  # per implementation, one array of final returns per env
        iv = poi_interval(x[OURS], x[SB3])  # the calibrated interval the ledger decides with
        means = "— | —" if env == "both" else " | ".join(_mean_sd(x[i][0]) for i in (OURS, SB3))
        rows.append(f"| {env} | {means} | {min(map(len, x[OURS]))} | {iv.point:.2f} [{iv.lo:.3f}, {iv.hi:.3f}] |")
    n_seeds = min(min(map(len, x[OURS])), min(map(len, x[SB3])))
    verdict = (f"undecided: fewer than {MIN_SEEDS} seeds per environment, where the interval is (near) degenerate"
               if n_seeds < MIN_SEEDS
               else "undecided: the interval is not defined" if not np.isfinite(iv.hi)
               else "not worse: the interval contains or lies above 0.5" if iv.hi >= 0.5
               else "WORSE: the interval lies below 0.5")
    return rows, n_seeds, verdict


def _sees(n_seeds: int, n_envs: int) -> str:
    """What the test can detect at `n_seeds` seeds in `n_envs` environments (`detectable_shift`)."""
    from analysis.stats import MIN_SEEDS

    if n_seeds < MIN_SEEDS:  # the ledger's rule (analysis.stats.MIN_SEEDS): no call on a degenerate interval
        return (f"What this test can see: nothing yet. At {n_seeds} seed(s) a side the interval of P(ours > SB3) is "
                f"(near) degenerate, so, as in the claims ledger, no verdict is drawn below {MIN_SEEDS} seeds.")
    where = "the one environment" if n_envs == 1 else f"each of {n_envs} environments"
    shift = detectable_shift(n_seeds, n_envs)
    can = f"{shift:.2f} seed-to-seed SDs" if shift is not None else f"more than {SHIFTS[-1]:.0f} seed-to-seed SDs"
    return (f"What this test can see: it calls ours worse only when the interval lies below 0.5. At {n_seeds} "
            f"seeds in {where} it does so in {POWER:.0%} of samples once SB3's final returns sit {can} above "
            f"ours in every environment (normal returns, {TRIALS} simulated samples per shift, the same "
            "interval; `detectable_shift`). A smaller gap can pass as not worse, so 'not worse' here rules out "
            "only a gap of that size.")


def report(out: Path, a: argparse.Namespace, files: list[Path]) -> Path:
    """Write ``out``/README.md and curves.png from ``files``, the runs this command planned: any other curve in
    the folder (another env, seed or depth) stays out of the table and the verdict."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from d2rl.config import parse_seeds

    df = pd.concat([pd.read_csv(p) for p in files], ignore_index=True)
    df = df[df["seed"].isin(list(parse_seeds(a.seeds)))]  # a packed file may hold more seeds than asked for
    final = df[df["step"] == df.groupby("env")["step"].transform("max")]
    envs_ = sorted(final["env"].unique())
    algo = a.algo.upper()
    mlp = a.arch == "mlp" and a.depth == 2
    title = f"# Our {algo} against Stable-Baselines3 {_sb3_version()}" if mlp else \
        f"# Our {algo}-{_net(a)} against Stable-Baselines3 {_sb3_version()} with d2rl.sb3's {algo} policy"
    sb3_as_ours = SB3_AS_OURS[a.algo].format(start=a.start_steps)
    if not mlp:
        from d2rl.agents import hp_class

        sb3_as_ours = (sb3_as_ours.replace(", net_arch [256, 256]", "") + f", policy d2rl.sb3.{algo}Policy with "
                       f"policy_kwargs arch={a.arch!r}, depth={a.depth}, width=256, "
                       f"init={hp_class(a.algo)().init!r} (our agent's)"
                       + ("; log-std clamp [-20, 2] (ours [-5, 2])" if a.algo == "sac" else ""))
    if a.algo == "td3":
        sb3_as_ours += (", that noise added to the warm-up's random actions too (SB3's TD3 as shipped)"
                        if a.sb3_warmup_noise else ", no noise on the warm-up's random actions (QuietWarmupTD3)")
    lines = [title, "",
             f"Budget: {a.steps:,} environment steps per run, seeds {a.seeds}, {_net(a)}, "
             f"{a.start_steps:,} uniform-random steps without updates, then one update per step; 10 deterministic "
             f"evaluation episodes every {a.eval_every:,} steps on the same seeded environments. "
             f"Command: `{_command(a, out)}` "
             "(see its docstring for every setting).", "",
             f"SB3 configured as ours: {sb3_as_ours}. "
             f"SB3's own defaults: {SB3_DEFAULTS[a.algo]}.", "",
             TABLE_HEAD, "|---|---|---|---|---|"]
    rows, n_seeds, verdict = verdict_table(final, envs_)
    lines += rows
    over = envs_[0] if len(envs_) == 1 else "both environments" if len(envs_) == 2 else f"all {len(envs_)} environments"
    lines += ["", f"Verdict on {over}: ours is {verdict}.", "", _sees(n_seeds, len(envs_)), ""]
    if a.fresh_seeds:
        fresh = list(parse_seeds(a.fresh_seeds))
        rows, n_fresh, verdict = verdict_table(final[final["seed"].isin(fresh)], envs_)
        lines += [f"Seeds {a.fresh_seeds} alone: run after the verdict on the earlier seeds was read, so none of their "
                  "results is one that verdict looked at. The same table and test on their final returns only:", "",
                  TABLE_HEAD, "|---|---|---|---|---|", *rows, "",
                  f"Verdict on {over}, seeds {a.fresh_seeds} alone: ours is {verdict}. {_sees(n_fresh, len(envs_))}",
                  ""]
    differ, matched = differences(our_settings(_settings(a), envs_[0]), sb3_settings(_settings(a), envs_[0]))
    lines += ["Differences left between the two sides:", "",
              *(f"- {d}" for d in differ or ["none among the settings compared"]), "",
              f"Settings compared and equal on both sides: {', '.join(matched)}. Each side draws its own random "
              "numbers (initial weights, noise, minibatches).", ""]
    fig, axes = plt.subplots(1, len(envs_), figsize=(5 * len(envs_), 3.6), squeeze=False)
    for ax, env in zip(axes[0], envs_):
        for impl, color in ((OURS, "C3"), (SB3, "C0")):
            c = df[(df["env"] == env) & (df["impl"] == impl)].groupby("step")["return"]
            m, sd = c.mean(), c.std(ddof=1).fillna(0.0)
            ax.plot(m.index, m.values, color=color, label=f"{'d2rl' if impl == OURS else 'SB3'} {algo}")
            ax.fill_between(m.index, m - sd, m + sd, color=color, alpha=0.2)
        ax.set_title(env)
        ax.set_xlabel("environment steps")
        ax.set_ylabel("evaluation return")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "curves.png", dpi=120)
    plt.close(fig)
    lines += ["![curves (mean ± SD over seeds)](curves.png)", "", "Curves: `curves/*.csv` (one file per run)."]
    path = out / "README.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _sb3_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("stable-baselines3")
    except PackageNotFoundError:
        return "(not installed)"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--algo", choices=tuple(OUT), default="sac", help="which agent to compare (default sac)")
    p.add_argument("--arch", default="mlp", help="trunk of policy and Q on both sides, a d2rl.nets arch (default mlp)")
    p.add_argument("--depth", type=int, default=2, help="hidden layers of every trunk (default 2)")
    p.add_argument("--envs", default=None, help="comma-separated; Gymnasium ids, or dmc:<domain>-<task> "
                   f"(default: {DEFAULT_ENVS['sac']} for sac, {DEFAULT_ENVS['td3']} for td3)")
    p.add_argument("--seeds", default="0-4")
    p.add_argument("--steps", type=int, default=50_000)
    p.add_argument("--start-steps", type=int, default=10_000, help="uniform-random steps without updates "
                   "(default 10,000; Table 1's DM Control runs use 1,000)")
    p.add_argument("--eval-every", type=int, default=5_000)
    p.add_argument("--jobs", type=int, default=1, help="runs at a time, one thread each (default 1)")
    p.add_argument("--out", default=None, help="report folder (default results/evidence/fidelity-sb3[-td3|-dmc])")
    p.add_argument("--impl", choices=("both", OURS, SB3), default="both", help="which side to run (default both)")
    p.add_argument("--no-pack", action="store_true", help="our side one seed a run (saved one file a seed, so a "
                   "cut-off sitting keeps every finished seed), instead of all seeds packed in one run")
    p.add_argument("--sb3-warmup-noise", action="store_true", help="TD3: SB3's own warm-up, its exploration noise "
                   "added to the uniform-random actions (the TD3 runs committed before this flag had it); default: "
                   "none, as ours")
    p.add_argument("--fresh-seeds", default=None, help="a subset of --seeds (e.g. those added after a first "
                   "verdict was read) whose own table and verdict the report adds")
    p.add_argument("--report-only", action="store_true")
    a = p.parse_args(argv)
    a.envs = a.envs or DEFAULT_ENVS[a.algo]
    from d2rl.config import ConfigError, parse_seeds

    try:
        seeds = list(parse_seeds(a.seeds))
        fresh = list(parse_seeds(a.fresh_seeds)) if a.fresh_seeds else []
    except ConfigError as e:
        p.error(str(e))
    if not set(fresh) <= set(seeds):
        p.error(f"--fresh-seeds {a.fresh_seeds} must be a subset of --seeds {a.seeds}")
    from d2rl.nets import ARCHS

    if a.arch not in ARCHS or a.depth < 1:
        p.error(f"bad --arch {a.arch!r} / --depth {a.depth}; arch one of {', '.join(sorted(ARCHS))}, depth >= 1")
    if a.steps < a.eval_every or a.jobs < 1:
        p.error(f"need --steps >= --eval-every and --jobs >= 1, got {a.steps}, {a.eval_every}, {a.jobs}")
    env_list = a.envs.split(",")
    dmc = [is_dmc(e) for e in env_list]
    if any(dmc) and not all(dmc):
        p.error(f"--envs {a.envs!r} mixes DM Control with Gymnasium tasks; compare one suite at a time")
    if all(dmc) and a.algo not in DMC_OUT:
        p.error(f"--algo {a.algo!r} has no DM Control check; valid on dmc: {', '.join(DMC_OUT)}")
    out = Path(a.out) if a.out else default_out(a)
    (out / "curves").mkdir(parents=True, exist_ok=True)
    jobs = []
    for env in env_list:
        if a.no_pack:
            jobs += [(OURS, env, [seed], out / "curves" / f"{OURS}-{_file(env)}-s{seed}.csv") for seed in seeds]
        else:
            jobs.append((OURS, env, seeds, out / "curves" / f"{OURS}-{_file(env)}.csv"))
        jobs += [(SB3, env, [seed], out / "curves" / f"{SB3}-{_file(env)}-s{seed}.csv") for seed in seeds]
    if not a.report_only:
        todo = [j for j in jobs if not j[3].exists() and a.impl in ("both", j[0])]
        print(f"{sum(j[3].exists() for j in jobs)} of {len(jobs)} runs already saved; running {len(todo)}", flush=True)
        if todo:
            s = _settings(a)
            with ProcessPoolExecutor(max_workers=a.jobs) as pool:
                for msg in pool.map(_job, *zip(*[(k, e, sd, s, str(path)) for k, e, sd, path in todo])):
                    print(msg, flush=True)
    missing = [j[3].name for j in jobs if not j[3].exists()]
    if missing:
        print(f"report not written: {len(missing)} runs still to do ({', '.join(missing)})")
        return 1
    print(f"wrote {report(out, a, [j[3] for j in jobs])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
