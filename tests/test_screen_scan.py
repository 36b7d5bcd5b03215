"""The one-pass scan behind the data checks (imu_model.log.scan), chunk by chunk and out of core."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from imu_model._scratch import Scratch
from imu_model.exceptions import DataQualityWarning
from imu_model.io.logs import read_log, write_log
from imu_model.log import scan as scan_mod
from imu_model.log.imu_log import ImuLog
from imu_model.log.quality import find_saturation, find_stuck, saturation_of_scan, stuck_of_scan
from imu_model.log.scan import equal_runs, scan_log
from imu_model.pipeline import screen_log


def _reference_runs(y):
    """(start, length) of every run of equal values, the plain way (runs of one included)."""
    change = np.flatnonzero(y[1:] != y[:-1]) + 1
    starts = np.concatenate(([0], change))
    return starts, np.diff(np.concatenate((starts, [y.size])))


@pytest.mark.parametrize("chunk", [None, 1, 2, 3, 7, 64])
def test_scan_in_chunks_gives_the_facts_of_the_whole_column(chunk):
    """Quantized columns with few levels (long runs, extremes taken often) and a constant one:
    runs, extreme counts, block means and spreads bit for bit, the value counts and the
    difference spread as computed on the whole column."""
    rng = np.random.default_rng(11)
    for _ in range(60):
        n = int(rng.integers(2, 300))
        y = rng.integers(0, int(rng.integers(1, 6)), n).astype(float)
        if rng.random() < 0.2:
            y[:] = 2.5
        table = np.column_stack([y, -3.0 * y])
        kw = {"mean_block": 5, "std_block": 4, "saturation_min_count": 2, "neighbours": 3}
        for j, st in enumerate(scan_log(table, run_floor=3, chunk=chunk, **kw)):
            col = table[:, j]
            s, ln = _reference_runs(col)
            keep = ln >= 3
            np.testing.assert_array_equal(st.run_starts, s[keep])
            np.testing.assert_array_equal(st.run_lengths, ln[keep])
            np.testing.assert_array_equal(st.run_values, col[s[keep]])
            assert (st.n_at_max, st.n_at_min) == (
                np.sum(col == col.max()),
                np.sum(col == col.min()),
            )
            np.testing.assert_array_equal(st.block_means, col[: n // 5 * 5].reshape(-1, 5).mean(1))
            np.testing.assert_array_equal(st.block_stds, col[: n // 4 * 4].reshape(-1, 4).std(1))
            want = np.std(np.diff(col)) if n >= 3 else 0.0
            assert st.diff_std == pytest.approx(want, rel=1e-9, abs=1e-12)
            v, c = np.unique(col, return_counts=True)
            if "high" in st.top:
                np.testing.assert_array_equal(st.top["high"][0], v[-4:])
                np.testing.assert_array_equal(st.top["high"][1], c[-4:])
            if "low" in st.top:
                np.testing.assert_array_equal(st.top["low"][1], c[:4])
            if st.value_counts is not None:
                np.testing.assert_array_equal(np.sort(st.value_counts), np.sort(c))


def test_equal_runs_lists_runs_of_two_or_more():
    y = np.array([1.0, 1.0, 2.0, 3.0, 3.0, 3.0, 4.0, 5.0, 5.0])
    starts, lengths = equal_runs(y)
    assert starts.tolist() == [0, 3, 7] and lengths.tolist() == [2, 3, 2]
    starts, lengths = equal_runs(np.arange(5.0))
    assert starts.size == 0 and lengths.size == 0


def test_the_scan_findings_are_those_of_the_detectors_on_the_column():
    """A quantized axis with a 3 s stuck stretch and a clipped rail: the scan's stuck and
    saturation findings (in chunks of 1000) are the detectors' on the whole column."""
    rng = np.random.default_rng(5)
    n, rate = 50_000, 100.0
    y = np.round(rng.normal(0.0, 8.0, n))  # 8 output steps of noise per sample
    y[20_000:20_300] = y[20_000]
    y = np.minimum(y, 20.0)  # a rail at 2.5 sigma: clipped in many runs
    table = y[:, None]
    kw = {"mean_block": 6000, "std_block": 1000, "saturation_min_count": 5, "neighbours": 3}
    for chunk in (None, 1000):
        (st,) = scan_log(table, run_floor=100, chunk=chunk, **kw)
        assert stuck_of_scan(st, axis="gyro_x", sample_rate_hz=rate) == find_stuck(
            y, axis="gyro_x", sample_rate_hz=rate
        )
        assert saturation_of_scan(st, axis="gyro_x") == find_saturation(y, axis="gyro_x")
    found = find_stuck(y, axis="gyro_x", sample_rate_hz=rate)
    assert found is not None and found.longest.start == 20_000 and found.longest.n_samples == 300
    (sat,) = find_saturation(y, axis="gyro_x")
    assert sat.side == "high" and sat.value == 20.0 and sat.n_at_limit == np.sum(y == 20.0)


def _screened(log):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DataQualityWarning)
        out = screen_log(log)
    return out, [str(w.message) for w in caught if issubclass(w.category, DataQualityWarning)]


def test_out_of_core_screening_finds_a_stuck_stretch_after_the_first_2_22_samples(
    tmp_path,
):
    """An out-of-core log of 2^22 + 300 000 samples at 100 Hz with the axis stuck for 5 s at
    t = 43 000 s (after sample 2^22): found, at its time, with the same warnings as the
    in-memory screening of the same file (chunks of SCAN_CHUNK rows cross many seams)."""
    assert scan_mod.SCAN_CHUNK < 1 << 22
    rng = np.random.default_rng(22)
    n, rate = (1 << 22) + 300_000, 100.0
    g = rng.normal(0.0, 1e-3, n)
    a0 = 4_300_000
    assert a0 > 1 << 22
    g[a0 : a0 + 500] = g[a0]
    log = ImuLog(samples=g[:, None], axes=("gyro_x",), sample_rate_hz=rate)
    path = tmp_path / "long.npz"
    write_log(log, path)
    mem, mem_warnings = _screened(read_log(path))
    with Scratch(tmp_path) as s:
        big = read_log(path, scratch=s)
        assert big.metadata["out_of_core"] is True
        out, got = _screened(big)
    stuck = [w for w in got if "stuck" in w]
    assert stuck == [
        f"gyro_x stuck: {g[a0]:.6g} for 5 s from t = 4.3e+04 s (1 run, 0.0 % of the log):"
        " under 1 % of the log, the axis is kept"
    ]
    assert got == mem_warnings
    assert out.axes == ("gyro_x",) and not any("first" in note for note in out.notes)
    assert mem.warnings == out.warnings


# ---- the time column, chunk by chunk ----------------------------------------------------------


def _time_columns(rng):
    """Seeded time columns: uniform, jittered, with gaps, backward steps and duplicates, and
    rounded to 10 ms (many equal steps: the median's rank falls among ties)."""
    for trial in range(150):
        n = int(rng.integers(2, 3000))
        kind = trial % 5
        t = np.arange(n) * 0.01
        if kind >= 1:
            t = t + rng.normal(0, 1e-4, n) * (trial % 3)
        if kind >= 2:
            for _ in range(int(rng.integers(0, 5))):
                t[int(rng.integers(1, n)) :] += rng.choice([0.05, -0.3, 0.02])
        if kind == 3 and n > 10:
            d = rng.integers(1, n, 5)
            t[d] = t[d - 1]
        if kind == 4:
            t = np.round(t, 2)
        yield t


def test_timestamps_checked_in_chunks_give_the_same_report_bit_for_bit():
    from imu_model.exceptions import InputError
    from imu_model.log.timing import check_timestamps, split_plan

    fields = ("backward", "duplicates", "gaps", "backward_steps_s", "gap_steps_s")
    n_problems = 0
    for t in _time_columns(np.random.default_rng(4)):
        try:
            ref = check_timestamps(t)
        except InputError as exc:
            for chunk in (2, 17):
                with pytest.raises(InputError, match="median time step"):
                    check_timestamps(t, chunk=chunk)
            assert "median time step" in str(exc)
            continue
        n_problems += not ref.ok
        for chunk in (2, 3, 17, 1000):
            got = check_timestamps(t, chunk=chunk)
            assert got.median_step_s == ref.median_step_s
            for f in fields:
                np.testing.assert_array_equal(getattr(got, f), getattr(ref, f))
            if not ref.ok:
                a, b = split_plan(ref), split_plan(got)
                assert a.segments == b.segments and np.array_equal(a.keep, b.keep)
    assert n_problems > 50  # the repairs were exercised


def test_a_csv_with_gaps_and_duplicates_read_out_of_core_is_the_one_read_in_memory(
    tmp_path, monkeypatch
):
    """Times checked and rows compacted in parts of 1000 rows: the same samples, times,
    segments and notes as the in-memory reader."""
    import imu_model.io.logs as logs

    monkeypatch.setattr(logs, "_SCALE_BLOCK", 1000)
    rng = np.random.default_rng(8)
    n = 12_000
    t = np.arange(n) * 0.01
    t[5000:] += 0.5  # a gap of 50 samples
    t[7001] = t[7000]  # a duplicated sample (then a step of 2: one more segment)
    t[9000:] -= 0.2  # a backward step
    g = rng.normal(0, 1e-3, n)
    rows = zip(t.tolist(), g.tolist(), strict=True)
    text = "time,gyro_x\n" + "".join(f"{a!r},{b!r}\n" for a, b in rows)
    path = tmp_path / "gaps.csv"
    path.write_text(text)
    fmt = logs.LogFormat(gaps="split")
    ref = read_log(path, fmt)
    with Scratch(tmp_path) as s:
        got = read_log(path, fmt, scratch=s)
        assert got.segments == ref.segments and len(got.segments) == 4
        assert got.n_samples == ref.n_samples == n - 1
        np.testing.assert_array_equal(got.column("gyro_x"), ref.column("gyro_x"))
        np.testing.assert_array_equal(got.time, ref.time)
        assert got.notes == ref.notes and got.sample_rate_hz == ref.sample_rate_hz


# ---- several runs out of core ------------------------------------------------------------------


def test_runs_pooled_out_of_core_give_the_in_memory_analysis(cli, tmp_path):
    """analyze RUN1 RUN2 --out-of-core always: each run read and screened in the scratch
    folder, joined there, the bounded engine on the pool: the in-memory numbers to 1e-12, and
    the scratch folder empty after."""
    import json

    from imu_model.sim.generators import NoiseTerms, simulate_log

    paths = []
    for i, n in enumerate((30_000, 21_000)):
        log = simulate_log(
            {"gyro_x": NoiseTerms(noise_density=1e-3, bias_random_walk=1e-4)},
            sample_rate_hz=50.0,
            n_samples=n,
            rng=[31, i],
            with_time=True,
        )
        paths.append(tmp_path / f"run{i + 1}.csv")
        write_log(log, paths[-1])
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    docs = {}
    for mode in ("never", "always"):
        out = tmp_path / f"{mode}.json"
        code, _, err = cli(
            "analyze", *paths, "--out-of-core", mode, "--scratch-dir", scratch, "-o", out,
            "--method", "overlapping,modified", "-q", "--table", "none",
        )  # fmt: skip
        assert code == 0, err
        docs[mode] = json.loads(out.read_text())
    assert list(scratch.iterdir()) == []
    a, b = docs["never"]["axes"]["gyro_x"], docs["always"]["axes"]["gyro_x"]
    for est in ("overlapping", "modified"):
        for key in ("adev", "edf", "ci_low", "ci_high"):
            np.testing.assert_allclose(
                np.array(b[est][key], float), np.array(a[est][key], float), rtol=1e-12, atol=0
            )
        assert a[est]["n_terms"] == b[est]["n_terms"] and a[est]["tau_s"] == b[est]["tau_s"]
    runs = docs["always"]["input"]["runs"]
    assert [r["samples"] for r in runs] == [30_000, 21_000]
