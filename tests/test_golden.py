"""The same seed gives the same curves as the recorded ones (tests/golden_curves.py regenerates them)."""

from __future__ import annotations

import json

import pytest
from golden_curves import CONFIGS, PATH, curves

RTOL = 1e-6
"""Relative tolerance. A seeded CPU run repeats bit for bit; a change that only reorders float sums shows up
here too (a training run amplifies rounding), and is regenerated with the rounding shown in the commit."""


@pytest.mark.slow
@pytest.mark.parametrize("algo", sorted(CONFIGS))
def test_seeded_run_reproduces_the_golden_curves(algo):
    golden = json.loads(PATH.read_text())[algo]
    assert golden["config"] == json.loads(json.dumps(CONFIGS[algo].to_dict())), "config changed: regenerate"
    fresh = curves(CONFIGS[algo])
    assert fresh.keys() == golden["curves"].keys()
    for member, metrics in golden["curves"].items():
        assert fresh[member].keys() == metrics.keys(), member
        for name, points in metrics.items():
            got = fresh[member][name]
            assert [s for s, _ in got] == [s for s, _ in points], (member, name)
            assert [v for _, v in got] == pytest.approx([v for _, v in points], rel=RTOL, abs=1e-6), (member, name)
