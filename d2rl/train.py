"""The training loop: K packed seeds, each with its own environment, replay and random streams.

Read top to bottom: build envs and agent, maybe resume, then for every environment step act
(uniform random during the start steps), store, update, and at every evaluation point evaluate,
measure srank, flush metrics and checkpoint. A checkpoint holds everything needed to continue:
weights, optimizers, replay, random states, step and the MLflow run ids.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from d2rl import agents, envs, identity, runtime
from d2rl.config import RunConfig, validate
from d2rl.tracking import Sink, run_tags, write_json

EVAL_SEED_OFFSET = 10_000  # evaluation envs get their own seeds, apart from the training envs
LOG_EVERY = 1_000  # environment steps between train-metric points


class NumericalFault(RuntimeError):
    pass


def _member_slice(sd: dict[str, torch.Tensor], k: int, K: int) -> dict[str, torch.Tensor]:
    """Member k's tensors from a packed state dict (leading axis K*m becomes m)."""
    out = {}
    for name, t in sd.items():
        m = t.shape[0] // K
        out[name] = t[k * m : (k + 1) * m].contiguous()
    return out


def save_weights(agent: Any, k: int, path: Path) -> Path:
    """Final weights of member k as safetensors (no pickle): ``<module>.<param>`` keys."""
    from safetensors.torch import save_file

    tensors = {}
    for mod_name, mod in agent.modules().items():
        for name, t in _member_slice(mod.state_dict(), k, agent.K).items():
            tensors[f"{mod_name}.{name}"] = t.detach().cpu()
    save_file(tensors, str(path))
    return path


def _atomic_save(obj: Any, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    os.close(fd)
    try:
        with open(tmp, "wb") as f:  # a file object: a full disk raises OSError (ENOSPC), not torch's "unexpected pos"
            torch.save(obj, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def load_checkpoint(path: Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=True)


def make_replay(cfg: RunConfig, hp: Any, obs_shape: tuple[int, ...], act_dim: int, repeat: int = 1):
    capacity = max(1, min(hp.buffer_size, math.ceil(cfg.steps / repeat)))
    if cfg.obs == "pixels":
        from d2rl.replay_pixels import FrameReplay

        return FrameReplay(len(cfg.seeds), capacity, obs_shape, act_dim, list(cfg.seeds), device=cfg.device)
    from d2rl.replay import ReplayBuffer

    return ReplayBuffer(len(cfg.seeds), capacity, obs_shape, act_dim, list(cfg.seeds), device=cfg.device)


def eval_seed(seed: int, episode: int, resets: int = 0) -> int:
    """Seed of evaluation environment ``episode`` of a member: apart from training seeds and each other."""
    return int(np.random.SeedSequence([seed, EVAL_SEED_OFFSET, episode, resets]).generate_state(1)[0])


def evaluate(agent: Any, eval_envs: list[list], episodes: int, device: torch.device) -> tuple[np.ndarray, np.ndarray]:
    """Mean and SD of the deterministic policy's return over ``episodes`` episodes, per member.

    Member k has P = ``len(eval_envs[k])`` environments that run side by side, so one batched policy call
    serves all K x P episodes of a step (from states P = episodes: evaluation costs about one episode of
    policy calls). With P = 1 (pixels: one renderer per member) the episodes run in turn. A finished
    environment waits for the others.
    """
    K, P = len(eval_envs), len(eval_envs[0])
    quota = [episodes // P + (e < episodes % P) for e in range(P)]
    returns: list[list[float]] = [[] for _ in range(K)]
    done = np.zeros((K, P), dtype=int)
    ep_ret = np.zeros((K, P))
    obs = [[env.reset()[0] for env in row] for row in eval_envs]
    while (done < np.array(quota)).any():
        x = torch.as_tensor(np.array(obs), device=device)  # [K, P, ...]
        act = agent.act(x[:, 0], explore=False)[:, None] if P == 1 else agent.act(x, explore=False)
        act = np.nan_to_num(act.cpu().numpy(), nan=0.0)  # a member with NaN weights: keep its simulator valid
        for k in range(K):
            for e, env in enumerate(eval_envs[k]):
                if done[k, e] >= quota[e]:
                    continue
                o, r, term, trunc, _ = env.step(act[k, e])
                ep_ret[k, e] += r
                obs[k][e] = o
                if term or trunc:
                    returns[k].append(ep_ret[k, e])
                    ep_ret[k, e] = 0.0
                    done[k, e] += 1
                    if done[k, e] < quota[e]:
                        obs[k][e] = env.reset()[0]
    arr = np.array(returns)
    return arr.mean(1), arr.std(1)


def train(cfg: RunConfig, sink: Sink, *, ckpt_dir: Path | None = None, resume: bool = True,
          progress: bool = True, tags: dict[str, str] | None = None) -> list[dict]:
    """Train every member of ``cfg.seeds``; return one summary per member."""
    validate(cfg)
    runtime.configure()
    K, seeds = len(cfg.seeds), list(cfg.seeds)
    hp = agents.hp_class(cfg.algo).resolve(cfg.hp_dict)
    make_env = lambda s: envs.make(cfg.env, seed=s, obs=cfg.obs, action_repeat=cfg.action_repeat)
    train_envs = [make_env(s) for s in seeds]
    parallel = cfg.eval_episodes if cfg.obs == "states" else 1  # pixels: one renderer per member
    eval_envs = [[make_env(eval_seed(s, e)) for e in range(parallel)] for s in seeds]
    # budgets count environment steps after action repeat (the paper's "100K step score"): one agent
    # decision advances `step` by the repeat
    repeat = int(envs.describe(cfg.env, cfg.obs, cfg.action_repeat)["env_action_repeat"])
    obs_shape = train_envs[0].observation_space.shape
    act_dim = train_envs[0].action_space.shape[0]
    with torch.random.fork_rng(devices=[]):
        agent = agents.make(cfg, obs_shape, act_dim)
    replay = make_replay(cfg, hp, obs_shape, act_dim, repeat)
    action_rngs = [np.random.default_rng([s, 0xAC7]) for s in seeds]
    srank_rngs = [np.random.default_rng([s, 0x5A2]) for s in seeds]

    step, run_ids, resets = 0, None, 0
    ckpt = Path(ckpt_dir) / "checkpoint.pt" if ckpt_dir else None
    if resume and ckpt is not None and ckpt.exists():
        state = load_checkpoint(ckpt)
        if state["config_hash"] != identity.trial_hash(cfg):
            raise RuntimeError(f"checkpoint {ckpt} belongs to another config; remove it or use another ckpt_dir")
        agent.load_state_dict(state["agent"])
        replay.load_state_dict(state["replay"])
        for rng, st in zip(action_rngs, state["action_rngs"]):
            rng.bit_generator.state = st
        step, run_ids, resets = int(state["step"]), state["run_ids"], int(state["resets"]) + 1

    params = {**{f"cfg.{k}": v for k, v in cfg.to_dict().items() if k != "hp"},
              **{f"hp.{k}": v for k, v in hp.to_dict().items()},
              **{f"env.{k}": v for k, v in envs.describe(cfg.env, cfg.obs, cfg.action_repeat).items()}}
    run_ids = sink.open(cfg, tags or {}, params, run_ids=run_ids)
    try:
        return _loop(cfg, agent, sink, run_ids, hp, train_envs, eval_envs, replay, action_rngs, srank_rngs,
                     step, resets, ckpt, progress, repeat)
    except BaseException as e:  # a crash marks the runs FAILED (a SIGKILL leaves them RUNNING: resumable)
        for k in range(K):
            try:
                sink.close(k, status="FAILED", reason=f"{type(e).__name__}: {e}")
            except Exception as close_error:  # noqa: BLE001 - the original error matters more
                print(f"could not mark run {k} FAILED: {close_error}")
        raise


def _loop(cfg, agent, sink, run_ids, hp, train_envs, eval_envs, replay, action_rngs, srank_rngs,
          step, resets, ckpt, progress, repeat: int = 1) -> list[dict]:
    K, seeds, device = len(cfg.seeds), list(cfg.seeds), torch.device(cfg.device)
    act_dim = train_envs[0].action_space.shape[0]
    failed: dict[int, str] = {}
    mean = None

    # A resumed run starts fresh episodes, seeded from (seed, step) so that resuming is repeatable.
    obs = np.stack([e.reset(seed=s + 7919 * resets if resets else s)[0] for e, s in zip(train_envs, seeds)])
    if resets:
        for row, s in zip(eval_envs, seeds):
            for e, env in enumerate(row):
                env.reset(seed=eval_seed(s, e, resets))
    ep_ret, ep_len = np.zeros(K), np.zeros(K, dtype=int)
    first = np.ones(K, dtype=bool)  # the observation starts an episode (pixel replay stores its stack)
    acc: dict[str, torch.Tensor] = {}
    n_acc, t_log, s_log = 0, time.perf_counter(), step
    last_eval = float("nan")
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=step, unit="step", dynamic_ncols=True, mininterval=1.0,
                   desc=f"{cfg.algo}-{cfg.arch_label()} {cfg.env} x{K}")
    start_steps, update_during_start = hp.start_steps, getattr(hp, "update_during_start", True)
    # wall time per phase, to show where a run spends it (speed issue: evaluation and logging overhead)
    clock = dict.fromkeys(("act", "env", "update", "eval", "log"), 0.0)
    tick = time.perf_counter

    while step < cfg.steps:
        # ---- act ---------------------------------------------------------------------------
        t0 = tick()
        if step < start_steps:
            act = np.stack([rng.uniform(-1.0, 1.0, act_dim) for rng in action_rngs]).astype(np.float32)
        else:
            act = agent.act(torch.as_tensor(obs, device=device), explore=True).cpu().numpy()
            act = np.nan_to_num(act, nan=0.0)  # a FAILED member (NaN weights) keeps its simulator valid
        # ---- step every member's environment ----------------------------------------------
        t1 = tick()
        clock["act"] += t1 - t0
        next_obs = np.empty_like(obs)
        rew, term = np.zeros(K, np.float32), np.zeros(K, np.float32)
        store_next = np.empty_like(obs)
        for k, env in enumerate(train_envs):
            o, r, te, tr, _ = env.step(act[k])
            rew[k], term[k] = r, float(te)
            store_next[k] = o
            ep_ret[k] += r
            ep_len[k] += 1
            if te or tr:
                if k not in failed:
                    sink.log(k, {"train/episode_return": ep_ret[k], "train/episode_length": ep_len[k]}, step + 1)
                ep_ret[k], ep_len[k] = 0.0, 0
                o, _ = env.reset()
            next_obs[k] = o
        replay.add(torch.as_tensor(obs, device=device), torch.as_tensor(act, device=device),
                   torch.as_tensor(rew, device=device), torch.as_tensor(store_next, device=device),
                   torch.as_tensor(term, device=device), first=first)
        first = ep_len == 0
        obs = next_obs
        prev, step = step, step + repeat
        # ---- learn ---------------------------------------------------------------------------
        t2 = tick()
        clock["env"] += t2 - t1
        if replay.size >= hp.batch_size and (update_during_start or step > start_steps):
            for _ in range(hp.updates_per_step):
                out = agent.update(replay.sample(hp.batch_size))
            for name, v in out.items():
                acc[name] = acc[name] + v if name in acc else v.clone()
            n_acc += 1
        t3 = tick()
        clock["update"] += t3 - t2
        # ---- log -----------------------------------------------------------------------------
        if step // LOG_EVERY > prev // LOG_EVERY or step >= cfg.steps:
            now = time.perf_counter()
            sps = (step - s_log) / max(now - t_log, 1e-9)
            t_log, s_log = now, step
            means = {n: (v / n_acc).cpu().numpy() for n, v in acc.items()} if n_acc else {}
            for k in range(K):
                if k in failed:
                    continue
                row = {n: float(v[k]) for n, v in means.items()}
                bad = [n for n, v in row.items() if not math.isfinite(v)]
                if bad:
                    failed[k] = f"non-finite {', '.join(bad)} at step {step}"
                    continue
                sink.log(k, {**row, "perf/sps": sps}, step)
            acc, n_acc = {}, 0
            if bar is not None:
                bar.set_postfix(sps=f"{sps * K:.0f}", eval=f"{last_eval:.1f}")
        # ---- evaluate, srank, checkpoint ---------------------------------------------------
        if step // cfg.eval_every > prev // cfg.eval_every or step >= cfg.steps:
            t4 = tick()
            for k in range(K):  # before evaluation and srank, which a member's NaN weights would break
                if k not in failed and not _weights_finite(agent, k):
                    failed[k] = f"non-finite weights at step {step}"
            mean, sd = evaluate(agent, eval_envs, cfg.eval_episodes, device)
            try:
                sr = srank_batch(agent, replay, cfg.srank_samples, srank_rngs)
            except torch.linalg.LinAlgError:  # a failed member's NaN features: no srank point for anyone this time
                sr = {}
            t_eval = tick() - t4
            clock["eval"] += t_eval
            t3 += t_eval  # evaluation is not logging
            for k in range(K):
                if k in failed:
                    continue
                sink.log(k, {"eval/return": mean[k], "eval/return_std": sd[k],
                             **{n: v[k] for n, v in sr.items()}}, step)
            last_eval = float(np.mean([mean[k] for k in range(K) if k not in failed] or [float("nan")]))
            sink.flush()
            if bar is not None:
                bar.set_postfix(eval=f"{last_eval:.1f}")
            if ckpt is not None:
                _atomic_save({"step": step, "config_hash": identity.trial_hash(cfg), "agent": agent.state_dict(),
                              "replay": replay.state_dict(), "run_ids": list(run_ids), "resets": resets,
                              "action_rngs": [r.bit_generator.state for r in action_rngs]}, ckpt)
        if bar is not None:
            bar.update(step - prev)
        clock["log"] += tick() - t3
        if len(failed) == K:
            break

    if bar is not None:
        bar.close()
    total = sum(clock.values())
    split = {f"perf/time_{n}": v for n, v in clock.items()}
    for k in range(K):
        if k not in failed:
            sink.log(k, {**split, "perf/time_total": total}, step)
    return _finish(cfg, agent, sink, run_ids, failed, mean, split)


def _weights_finite(agent: Any, k: int) -> bool:
    for mod in agent.modules().values():
        for t in _member_slice(mod.state_dict(), k, agent.K).values():
            if not torch.isfinite(t).all():
                return False
    return True


@torch.no_grad()
def srank_batch(agent: Any, replay: Any, n: int, rngs: list) -> dict[str, list[int]]:
    """srank over a fixed batch: the same replay rows (drawn once per evaluation, seeded) per member."""
    n = min(n, replay.size)
    idx = torch.from_numpy(np.stack([rng.choice(replay.size, size=n, replace=False) for rng in rngs]))
    b = replay.gather(idx.to(replay.device)) if hasattr(replay, "gather") else {
        "obs": replay.obs[replay._rows, idx], "act": replay.act[replay._rows, idx]}
    return agent.srank_metrics(b["obs"], b["act"])


def _finish(cfg: RunConfig, agent: Any, sink: Sink, run_ids: list[str], failed: dict[int, str],
            final: Any, split: dict[str, float]) -> list[dict]:
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, seed in enumerate(cfg.seeds):
            if k in failed:
                sink.close(k, status="FAILED", reason=failed[k])
            else:
                w = save_weights(agent, k, Path(tmp) / "weights.safetensors")
                sink.log_artifact(k, w)
                c = write_json(Path(tmp) / "config.json",
                               {**cfg.for_seed(seed).to_dict(), "tags": run_tags(cfg, seed),
                                "hp_resolved": agents.hp_class(cfg.algo).resolve(cfg.hp_dict).to_dict()})
                sink.log_artifact(k, c)
                sink.close(k, status="FINISHED")
            out.append({"run_id": run_ids[k], "seed": seed, "status": "FAILED" if k in failed else "FINISHED",
                        "final_return": None if final is None or k in failed else float(final[k]),
                        "reason": failed.get(k), "time": split})
    return out
