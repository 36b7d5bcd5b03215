"""CPU time of the data checks of `imu-model analyze` (pipeline.screen_log), in and out of core.

The checks of a log read for analysis (units, representability, a drifting or
disturbed start, stuck and saturated axes) run as one pass over the samples
(imu_model.log.scan).  This prints their CPU time (user + system of this
process, best of ``--repeat``; the machine is shared, so the wall time says
little) on one axis of ``--samples`` simulated samples at 100 Hz (white noise,
a random walk and an offset: every value distinct, as from a float sensor),

* in memory, against the overlapping + modified Allan curves of the same log
  computed in the same run (the work the checks come before: their ratio is the
  share of the command they take);
* out of core: the same log read from an ``.npz`` into a scratch folder, the
  checks reading it in chunks of ``imu_model.log.scan.SCAN_CHUNK`` rows, with the
  peak RSS growth (VmHWM) over the read log;
* for a quantized axis (the same noise rounded to 1/8 of its standard deviation:
  some extremes are taken several times), where the saturation test counts the
  values next to them in a second pass.

Target (issue 11): <= 0.15 s CPU for 1e7 samples x 1 axis in memory.  Nothing
is timed by a test; this prints figures.

Usage::

    nice -n 10 python benchmarks/bench_screen.py [--samples 1e7] [--repeat 3]
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def _best(fn, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        c = _cpu()
        fn()
        best = min(best, _cpu() - c)
    return best


def _hwm() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return 0


def _reset_hwm() -> int:
    """Reset VmHWM to the current RSS (Linux: 5 > /proc/self/clear_refs); the RSS then."""
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")
    return _hwm()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=float, default=1e7)
    ap.add_argument("--repeat", type=int, default=3)
    opts = ap.parse_args()

    from imu_model import ImuLog, NoiseTerms, write_log
    from imu_model._scratch import Scratch
    from imu_model.allan.estimators import allan_curves
    from imu_model.io.logs import read_log
    from imu_model.log.scan import SCAN_CHUNK
    from imu_model.pipeline import screen_log
    from imu_model.sim.generators import simulate_rate

    n = int(opts.samples)
    rate = 100.0
    y = simulate_rate(
        NoiseTerms(noise_density=1e-3, bias_random_walk=1e-5, offset=2e-3), n, rate, rng=7
    )
    log = ImuLog(samples=y[:, None], axes=("gyro_x",), sample_rate_hz=rate)
    warnings.simplefilter("ignore")
    screen_log(log)  # imports and first touches out of the timing
    screen = _best(lambda: screen_log(log), opts.repeat)
    allan = _best(
        lambda: allan_curves(log, estimators=("overlapping", "modified"), out_of_core=False),
        opts.repeat,
    )
    print(f"{n} samples x 1 axis at {rate:g} Hz, CPU best of {opts.repeat}")
    print(f"  in memory:   screen_log {screen:.3f} s   (target <= 0.15 s for 1e7 samples)")
    print(f"  Allan overlapping + modified of the same log {allan:.3f} s;"
          f" screen / Allan = {screen / allan:.3f}")  # fmt: skip

    sigma = float(np.std(np.diff(y))) / np.sqrt(2.0)
    q = ImuLog(samples=(np.round(y / (sigma / 8)) * (sigma / 8))[:, None], axes=("gyro_x",),
               sample_rate_hz=rate)  # fmt: skip
    quant = _best(lambda: screen_log(q), opts.repeat)
    print(f"  quantized to 1/8 sigma: screen_log {quant:.3f} s")

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "big.npz"
        write_log(log, path)
        with Scratch(Path(d)) as s:
            big = read_log(path, scratch=s)
            assert big.metadata["out_of_core"]
            before = _reset_hwm()
            ooc = _best(lambda: screen_log(big), opts.repeat)
            grew = _hwm() - before
        print(
            f"  out of core (read from an .npz into scratch, chunks of {SCAN_CHUNK} rows):"
            " screen_log"
            f" {ooc:.3f} s; peak RSS {grew / 1e6:.0f} MB above the RSS before the checks"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
