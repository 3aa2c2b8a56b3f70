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
half the budget unlearned.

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
repeats its numbers), per environment and over both.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import ClassVar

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
DIFFERENCES = {
    "sac": [
        "temperature learning rate: ours 1e-4 (the paper's table), SB3 3e-4 (one learning rate for actor, critic "
        "and temperature)",
        "log-std clamp: ours [-5, 2] (the paper's listing), SB3 [-20, 2]",
        "initialisation: ours Xavier-uniform weights and zero biases, SB3 PyTorch's nn.Linear default",
        "update order: ours samples the actor's actions after the critic step; SB3 samples them before it (and "
        "steps the temperature first), then scores them with the updated critic",
    ],
    "td3": [
        "none in the hyperparameters or the initialisation (both PyTorch's nn.Linear default): both sides follow "
        "the TD3 authors' defaults listed above; each side draws its own random numbers",
    ],
}
DMC_DIFFERENCES = [
    "environment code: ours d2rl.envs.dmc (observation keys in sorted order), SB3's DMCGym here (dm_control's "
    "own key order); the same tasks, seeds, rewards and 1,000-step time limit, which both treat as a truncation",
]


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


def _make(env: str, seed: int, side: str):
    """The env one side trains or evaluates on: ours through d2rl.envs; SB3's on DM Control through DMCGym."""
    if side == SB3 and is_dmc(env):
        return DMCGym(family_id(env).split(":", 1)[1], seed)
    from d2rl import envs

    return envs.make(family_id(env), seed=seed)


def _file(env: str) -> str:
    return env.replace(":", "-")


def _settings(a: argparse.Namespace) -> dict:
    return {"algo": a.algo, "steps": a.steps, "start_steps": a.start_steps, "eval_every": a.eval_every,
            "eval_episodes": 10, "width": 256, "batch_size": 256, "arch": a.arch, "depth": a.depth}


def _sb3_is_mlp(s: dict) -> bool:
    """MLP 2 x W: SB3's own MlpPolicy (net_arch); any other trunk: d2rl.sb3's policy of that architecture."""
    return s["arch"] == "mlp" and s["depth"] == 2


def _net(a: argparse.Namespace) -> str:
    return f"{'MLP' if a.arch == 'mlp' else a.arch.upper() if a.arch == 'd2rl' else a.arch} {a.depth} x 256"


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
                     *(["--no-pack"] if a.no_pack else []),
                     *([f"--out {_shown(out)}"] if out.resolve() != default_out(a).resolve() else [])])


def _shown(path: Path) -> str:
    """A path inside the repository relative to its root (what a user's clone has), any other as given."""
    return str(path.resolve().relative_to(ROOT)) if path.resolve().is_relative_to(ROOT) else str(path)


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
        hp={"start_steps": s["start_steps"], "update_during_start": False, "batch_size": s["batch_size"]})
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


def _sb3_model(train_env, seed: int, s: dict):
    """SB3's SAC or TD3 configured as ours (module docstring)."""
    from stable_baselines3 import SAC, TD3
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
              "policy_kwargs": policy_kwargs, "seed": seed, "device": "cpu", "verbose": 0}
    if s["algo"] == "sac":
        return SAC(policy, train_env, ent_coef="auto_0.1", target_entropy="auto", **common)
    n = train_env.action_space.shape[-1]  # SB3 adds the noise to actions scaled to [-1, 1]: units of max action
    return TD3(policy, train_env, action_noise=NormalActionNoise(np.zeros(n), 0.1 * np.ones(n)), policy_delay=2,
               target_policy_noise=0.2, target_noise_clip=0.5, **common)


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


def report(out: Path, a: argparse.Namespace, files: list[Path]) -> Path:
    """Write ``out``/README.md and curves.png from ``files``, the runs this command planned: any other curve in
    the folder (another env, seed or depth) stays out of the table and the verdict."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from analysis.stats import MIN_SEEDS, poi_interval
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
    lines = [title, "",
             f"Budget: {a.steps:,} environment steps per run, seeds {a.seeds}, {_net(a)}, "
             f"{a.start_steps:,} uniform-random steps without updates, then one update per step; 10 deterministic "
             f"evaluation episodes every {a.eval_every:,} steps on the same seeded environments. "
             f"Command: `{_command(a, out)}` "
             "(see its docstring for every setting).", "",
             f"SB3 configured as ours: {sb3_as_ours}. "
             f"SB3's own defaults: {SB3_DEFAULTS[a.algo]}.", "",
             "| env | d2rl (mean ± SD) | SB3 (mean ± SD) | seeds | P(d2rl > SB3) [95% CI] |", "|---|---|---|---|---|"]
    for env in envs_ + ["both"]:
        sel = final if env == "both" else final[final["env"] == env]
        cols = envs_ if env == "both" else [env]
        x = {impl: [sel[(sel["impl"] == impl) & (sel["env"] == e)]["return"].to_numpy() for e in cols]
             for impl in (OURS, SB3)}  # per implementation, one array of final returns per env
        iv = poi_interval(x[OURS], x[SB3])  # the calibrated interval the ledger decides with
        lo, hi = iv.lo, iv.hi
        means = "— | —" if env == "both" else " | ".join(_mean_sd(x[i][0]) for i in (OURS, SB3))
        lines.append(f"| {env} | {means} | {min(map(len, x[OURS]))} | {iv.point:.2f} [{lo:.3f}, {hi:.3f}] |")
    n_seeds = min(min(map(len, x[OURS])), min(map(len, x[SB3])))
    verdict = (f"undecided: fewer than {MIN_SEEDS} seeds per environment, where the interval is (near) degenerate"
               if n_seeds < MIN_SEEDS
               else "undecided: the interval is not defined" if not np.isfinite(hi)
               else "not worse: the interval contains or lies above 0.5" if hi >= 0.5
               else "WORSE: the interval lies below 0.5")
    differences = DIFFERENCES[a.algo] + (DMC_DIFFERENCES if all(map(is_dmc, envs_)) else [])
    where = "the one environment" if len(envs_) == 1 else f"each of {len(envs_)} environments"
    over = envs_[0] if len(envs_) == 1 else "both environments" if len(envs_) == 2 else f"all {len(envs_)} environments"
    if n_seeds < MIN_SEEDS:  # the ledger's rule (analysis.stats.MIN_SEEDS): no call on a degenerate interval
        sees = (f"What this test can see: nothing yet. At {n_seeds} seed(s) a side the interval of P(ours > SB3) is "
                f"(near) degenerate, so, as in the claims ledger, no verdict is drawn below {MIN_SEEDS} seeds.")
    else:
        shift = detectable_shift(n_seeds, len(envs_))
        can = (f"{shift:.2f} seed-to-seed SDs" if shift is not None
               else f"more than {SHIFTS[-1]:.0f} seed-to-seed SDs")
        sees = (f"What this test can see: it calls ours worse only when the interval lies below 0.5. At {n_seeds} "
                f"seeds in {where} it does so in {POWER:.0%} of samples once SB3's final returns sit {can} above "
                f"ours in every environment (normal returns, {TRIALS} simulated samples per shift, the same "
                "interval; `detectable_shift`). A smaller gap can pass as not worse, so 'not worse' here rules out "
                "only a gap of that size.")
    lines += ["", f"Verdict on {over}: ours is {verdict}.", "", sees, "",
              "Differences left between the two sides:", "", *(f"- {d}" for d in differences), ""]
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
    p.add_argument("--report-only", action="store_true")
    a = p.parse_args(argv)
    a.envs = a.envs or DEFAULT_ENVS[a.algo]
    from d2rl.config import ConfigError, parse_seeds

    try:
        seeds = list(parse_seeds(a.seeds))
    except ConfigError as e:
        p.error(str(e))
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
