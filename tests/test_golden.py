"""The same seed gives the same curves as the recorded ones (tests/golden_curves.py regenerates them)."""

from __future__ import annotations

import json

import pytest
from golden_curves import CONFIGS, PATH, curves, recorded_kind

from d2rl.tracking import cpu_model, machine_kind

RTOL = 1e-6
"""Relative tolerance. A seeded CPU run repeats bit for bit; a change that only reorders float sums shows up
here too (a training run amplifies rounding), and is regenerated with the rounding shown in the commit."""


@pytest.mark.slow
@pytest.mark.parametrize("algo", sorted(CONFIGS))
def test_seeded_run_reproduces_the_golden_curves(algo):
    """Against the curves recorded on this kind of machine; on a kind with none recorded, against a second run
    here (same seed, same curve), and the kind is named so that its curves can be recorded."""
    data = json.loads(PATH.read_text())
    recorded = data.get(recorded_kind(data, machine_kind()) or "")
    if recorded is None:
        golden = {"config": CONFIGS[algo].to_dict(), "curves": curves(CONFIGS[algo])}
        print(f"no golden curves for {machine_kind()}: compared with a second run (python tests/golden_curves.py "
              "records them)")
    else:
        golden = recorded[algo]
    assert golden["config"] == json.loads(json.dumps(CONFIGS[algo].to_dict())), "config changed: regenerate"
    fresh = curves(CONFIGS[algo])
    assert fresh.keys() == golden["curves"].keys()
    for member, metrics in golden["curves"].items():
        assert fresh[member].keys() == metrics.keys(), member
        for name, points in metrics.items():
            got = fresh[member][name]
            assert [s for s, _ in got] == [s for s, _ in points], (member, name)
            assert [v for _, v in got] == pytest.approx([v for _, v in points], rel=RTOL, abs=1e-6), (member, name)


def test_recorded_kind_takes_the_most_specific_entry():
    data = {"x86_64-AVX512-GenuineIntel": {}, "x86_64-AVX512-AuthenticAMD-25.17": {}}
    assert recorded_kind(data, "x86_64-AVX512-AuthenticAMD-25.17") == "x86_64-AVX512-AuthenticAMD-25.17"
    assert recorded_kind(data, "x86_64-AVX512-GenuineIntel-6.143") == "x86_64-AVX512-GenuineIntel"
    assert recorded_kind(data, "x86_64-AVX512-AuthenticAMD-26.2") is None  # another AMD model: not these curves
    assert recorded_kind(data, "x86_64-AVX2") is None


def test_cpu_model_reads_the_first_processor():
    amd = "processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 25\nmodel\t\t: 17\nmodel name\t: AMD EPYC\n\n" \
          "processor\t: 1\nvendor_id\t: GenuineIntel\ncpu family\t: 6\nmodel\t\t: 143\n"
    assert cpu_model(amd) == "AuthenticAMD-25.17"
    arm = "processor\t: 0\nBogoMIPS\t: 243.75\nCPU implementer\t: 0x41\nCPU part\t: 0xd0c\n"
    assert cpu_model(arm) == "0x41-0xd0c"
    assert cpu_model("") == ""
