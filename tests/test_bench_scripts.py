"""The bench scripts' own arithmetic: what they print must be what they claim to measure."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

BENCH = Path(__file__).resolve().parent.parent / "bench"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, BENCH / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_her_replay_stats_counts_the_episodes_whose_goal_moved():
    stats = _load("her_replay_stats")
    ag = np.zeros((2, 4 * 5, 3))  # 2 members, 4 episodes of 5 transitions
    ag[0, 5 + 3, 0] = 0.02   # member 0, episode 1: the object moves 2 cm
    ag[0, 15 + 1, 2] = 0.005  # episode 3: 5 mm, under the 1 cm bar
    ag[1, 10:15, 1] = 0.3    # member 1, episode 2: displaced from its first step on: never moved within it
    ag[1, 14, 1] = 0.5       # ... until its last step, 20 cm on
    assert stats.moved_fractions(ag, 5, 0.01, 2) == [[0.5, 0.0], [0.0, 0.5]]
    assert stats.moved_fractions(ag, 5, 0.001, 1) == [[0.5], [0.25]]


def test_fidelity_detectable_shift_grows_as_seeds_shrink():
    fid = _load("fidelity_sb3")
    many, few = fid.detectable_shift(5, 2, trials=60), fid.detectable_shift(3, 1, trials=60)
    assert many is not None and (few is None or few > many)
    assert fid.family_id("HalfCheetah-v5") == "gym:HalfCheetah-v5" and fid.is_dmc("dmc:walker-walk")


def test_the_dmc_adapter_is_seeded_and_ends_by_truncation():
    fid = _load("fidelity_sb3")
    a, b = fid.DMCGym("cartpole-swingup", 3), fid.DMCGym("cartpole-swingup", 3)
    oa, ob = a.reset()[0], b.reset()[0]
    assert oa.shape == a.observation_space.shape and np.array_equal(oa, ob)
    steps, trunc = 0, False
    while not trunc:
        _, r, term, trunc, _ = a.step(np.zeros(a.action_space.shape))
        assert not term and 0.0 <= r <= 1.0
        steps += 1
    assert steps == 1000
    other = fid.DMCGym("cartpole-swingup", 4).reset()[0]
    assert not np.array_equal(oa, other)
    for env in (a, b):
        env.close()


def test_fidelity_report_reads_only_the_runs_its_command_planned(tmp_path):
    """A curve left in the folder by another command (another env, a seed not asked for) must not reach the
    table or the verdict: a Walker2d-only report once printed HalfCheetah and Hopper rows beside it."""
    import pandas as pd

    fid = _load("fidelity_sb3")
    curves = tmp_path / "curves"
    curves.mkdir()

    def run(impl, env, seed, final):
        rows = [(impl, env, seed, step, final * step / 10) for step in (5, 10)]
        pd.DataFrame(rows, columns=["impl", "env", "seed", "step", "return"]).to_csv(
            curves / f"{impl}-{env}-s{seed}.csv", index=False)

    for seed in (0, 1):
        run("d2rl", "HalfCheetah-v5", seed, 1000.0 + seed)
        run("sb3", "HalfCheetah-v5", seed, 1100.0 + seed)
    run("sb3", "HalfCheetah-v5", 2, 1e6)  # a seed outside --seeds 0-1
    run("sb3", "Hopper-v5", 0, 5.0)       # another env's run, its partner missing
    rc = fid.main(["--algo", "td3", "--envs", "HalfCheetah-v5", "--seeds", "0-1", "--no-pack", "--steps", "10",
                   "--eval-every", "5", "--report-only", "--out", str(tmp_path)])
    text = (tmp_path / "README.md").read_text()
    assert rc == 0 and "Hopper" not in text and "nan" not in text
    assert ("`python bench/fidelity_sb3.py --algo td3 --envs HalfCheetah-v5 --seeds 0-1 --steps 10 --eval-every 5 "
            f"--no-pack --out {tmp_path}`") in text  # the command that repeats these runs, writing where they are
    assert "| HalfCheetah-v5 | 1000 ± 1 | 1100 ± 1 | 2 | 0.00" in text
    # 2 seeds a side: every SB3 run beats ours, yet the interval is degenerate there, so no verdict either way
    assert "Verdict on HalfCheetah-v5: ours is undecided: fewer than 3 seeds" in text
    assert "What this test can see: nothing yet" in text


def test_fidelity_report_of_one_seed_prints_no_nan_and_no_verdict(tmp_path):
    """A report written after the first seed of a seed-by-seed sweep once read '413 ± nan' and 'not worse'."""
    import pandas as pd

    fid = _load("fidelity_sb3")
    (tmp_path / "curves").mkdir()
    for impl, final in (("d2rl", 400.0), ("sb3", 800.0)):
        rows = [(impl, "Hopper-v5", 0, step, final * step / 10) for step in (5, 10)]
        pd.DataFrame(rows, columns=["impl", "env", "seed", "step", "return"]).to_csv(
            tmp_path / "curves" / f"{impl}-Hopper-v5-s0.csv", index=False)
    assert fid.main(["--algo", "td3", "--envs", "Hopper-v5", "--seeds", "0", "--no-pack", "--steps", "10",
                     "--eval-every", "5", "--report-only", "--out", str(tmp_path)]) == 0
    text = (tmp_path / "README.md").read_text()
    assert "nan" not in text and "| Hopper-v5 | 400 (1 seed) | 800 (1 seed) | 1 |" in text
    assert "ours is undecided: fewer than 3 seeds" in text and "not worse" not in text.split("Differences")[0]
