"""Learning checks on FetchReach: DDPG+HER and SAC+HER with D2RL reach a high evaluation success.

Public DDPG+HER runs reach 100% test success on FetchReach after about 2,000 environment steps with one
worker (docs/agents-and-tasks.md); a uniform-random policy succeeds in well under 10% of episodes.
"""

from __future__ import annotations

import pytest

from d2rl.config import RunConfig
from d2rl.tracking import MemorySink
from d2rl.train import train


def _success(algo: str, steps: int, capsys, **hp) -> list[float]:
    """Evaluation success every 500 steps (10 episodes each) of one seed; printed as it is seen, since the closing
    note reports these curves (pytest shows the line without -s)."""
    cfg = RunConfig(algo=algo, env="fetch:FetchReach-v4", seeds=(0,), steps=steps, eval_every=500,
                    eval_episodes=10, policy_arch="d2rl", q_arch="d2rl", policy_depth=4, q_depth=4,
                    policy_width=256, q_width=256).replace(hp=hp)
    sink = MemorySink()
    out = train(cfg, sink, progress=False)
    assert out[0]["status"] == "FINISHED"
    points = sink.curve(0, "eval/success")
    with capsys.disabled():
        print(f"\n{algo} D2RL-4 x 256, FetchReach-v4, seed 0, eval/success (10 episodes) at step: "
              + ", ".join(f"{s}: {v:.1f}" for s, v in points))
    return [v for _, v in points]


@pytest.mark.slow
def test_ddpg_her_d2rl_learns_fetch_reach(capsys):
    # 5,000 steps: seed 0 holds 0.8 from 1,500 to 4,000 steps and reaches 1.0 at 4,500 on an AMD AVX-512 machine; on
    # the Intel AVX-512 and AMD AVX2 ones it passed within 4,000. Each kind of CPU rounds otherwise: its own curve
    curve = _success("ddpg_her", 5000, capsys)
    assert curve[0] <= 0.2  # it starts near random
    # reaches 0.9 (public runs: 1.0) and keeps at least 8 of 10 episodes at the last two evaluations: a single
    # episode either way (0.1) must not decide the test, random reaching is near 0.1
    assert max(curve) >= 0.9 and min(curve[-2:]) >= 0.8, curve


@pytest.mark.veryslow  # the suite's longest; DDPG+HER's Reach test (Figure 7's agent) stays in the default run
def test_sac_her_d2rl_learns_fetch_reach(capsys):
    curve = _success("sac_her", 4000, capsys, start_steps=500)
    assert curve[0] <= 0.2
    # reaches 0.9 (public runs: 1.0) and keeps at least 8 of 10 episodes at the last two evaluations: a single
    # episode either way (0.1) must not decide the test, random reaching is near 0.1
    assert max(curve) >= 0.9 and min(curve[-2:]) >= 0.8, curve
