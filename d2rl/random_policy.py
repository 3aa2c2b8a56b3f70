"""The uniform-random policy's score on a run's own evaluation episodes.

A reduced budget decides a claim only if its baseline has learned something: issue 13 asks for a final score of
at least three times a uniform-random policy's, "measured on the same evaluation episodes". Member k of a run
evaluates on environments seeded `train.eval_seed(seed_k, e)`, e = 0..episodes-1; this plays one episode in each
of those, with actions drawn uniformly from the action box (a stream of its own, seeded by the member's seed), so
the floor is that of the run's first evaluation point.
"""

from __future__ import annotations

import numpy as np

from d2rl import envs
from d2rl.config import RunConfig

RANDOM_STREAM = 0x7A4D
"""Second entry of the action stream's seed: apart from the training streams of `train.build`."""


def random_scores(cfg: RunConfig) -> dict[int, tuple[float, float]]:
    """Per seed of ``cfg``: (mean return, success rate) of uniform-random actions over ``cfg.eval_episodes``
    evaluation episodes; the success rate is NaN where the env reports no ``is_success``."""
    from d2rl.train import env_kwargs, eval_seed

    out: dict[int, tuple[float, float]] = {}
    for seed in cfg.seeds:
        rng = np.random.default_rng([seed, RANDOM_STREAM])
        returns, successes = [], []
        for e in range(cfg.eval_episodes):
            env = envs.make(cfg.env, seed=eval_seed(seed, e), **env_kwargs(cfg))
            try:
                low, high = env.action_space.low, env.action_space.high
                env.reset()
                total, done, info = 0.0, False, {}
                while not done:
                    _, r, term, trunc, info = env.step(rng.uniform(low, high).astype(env.action_space.dtype))
                    total += float(r)
                    done = term or trunc
                returns.append(total)
                successes.append(float(info.get("is_success", np.nan)))
            finally:
                env.close()
        out[seed] = (float(np.mean(returns)), float(np.mean(successes)))
    return out
