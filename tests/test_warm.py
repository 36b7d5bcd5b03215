"""The kernels an analysis loads on a thread of its own (imu_model.allan._warm).

The warm-up must load the very compiled variants the analysis then calls: a
variant of other types would be compiled for nothing on a first run, and one it
missed would leave the loading on the analysis's own path.  A child process
starts from no compiled variant in memory (they come from the cache or are
compiled), so the signatures it lists are those of the warm-up and the analysis
(a record of 60,000 samples: every tau in the lane kernel).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

_CHILD = textwrap.dedent(
    """
    import json, sys
    from imu_model.allan import prepare_kernels
    from imu_model.allan import _kernels, _lanes
    from imu_model import NoiseTerms, simulate_log
    from imu_model.allan import allan_curves

    def signatures():
        out = {}
        for mod in (_kernels, _lanes):
            for name in dir(mod):
                f = getattr(mod, name)
                if hasattr(f, "signatures"):
                    out[name] = sorted(str(s) for s in f.signatures)
        return out

    estimators = sys.argv[1]
    prepare_kernels(estimators).join()
    warm = signatures()
    log = simulate_log({"gyro_x": NoiseTerms(noise_density=1e-3, bias_instability=1e-5)},
                       sample_rate_hz=100.0, n_samples=60_000, rng=4)
    allan_curves(log, estimators=estimators.split(","))
    print(json.dumps({"warm": warm, "after": signatures()}))
    """
)


@pytest.mark.parametrize("estimators", ["overlapping,modified", "overlapping", "standard"])
def test_the_warm_up_loads_the_variants_the_analysis_calls_and_no_other(estimators):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, estimators],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    )
    got = json.loads(out.stdout.strip().splitlines()[-1])
    warm, after = got["warm"], got["after"]
    # the analysis compiled nothing the warm-up had not (same types, one variant each) ...
    for name, sigs in after.items():
        assert sigs == warm[name], name
    # ... and the warm-up loaded nothing the analysis did not use
    used = {name for name, sigs in warm.items() if sigs}
    assert "phase_into" in used and "_block_lag1_moments" in used
    assert all(len(sigs) == 1 for sigs in warm.values() if sigs)
    wants = {
        "overlapping,modified": {"_lane_sums", "_interleave_into"},
        "overlapping": {"_overlapping_sums_lanes"},
        "standard": {"_standard_sums"},
    }[estimators]
    assert wants <= used
    kernels = {"_lane_sums", "_modified_sums", "_overlapping_sums_lanes", "_standard_sums"}
    assert used & kernels == wants & kernels
