"""Issue 11 part 2: the memory-bounded Allan engine equals the in-memory one (1e-12 relative),
and its scratch files go away whatever happens."""

from __future__ import annotations

import errno
import os

import numpy as np
import pytest

from imu_model._scratch import Scratch, release
from imu_model.allan.bounded import bounded_sums
from imu_model.allan.estimators import allan_curves, allan_variances, averaging_factors, phase
from imu_model.allan.noise_id import alphas_from_phase
from imu_model.exceptions import InputError
from imu_model.log.imu_log import ImuLog
from imu_model.sim.generators import NoiseTerms, simulate_rate

EST = ("overlapping", "modified", "standard")
#: The bound the issue sets; the engines agree to about 1e-14 (rounding of the means and
#: of where the moving sum restarts).
RTOL = 1e-12


def _record(rng, n, *, offset=0.3):
    # white rate noise, a random walk and a large offset: the offset is where the mean
    # removal matters, the random walk makes the phase far larger than its differences
    terms = NoiseTerms(noise_density=1e-3, bias_instability=2e-5, bias_random_walk=1e-4)
    return simulate_rate(terms, n, 100.0, rng=rng) + offset


def _avar(totals, ms, tau0):
    out = {}
    for e, (s, n) in totals.items():
        norm = 2.0 * (ms * tau0) ** 2 * n * (ms.astype(float) ** 2 if e == "modified" else 1.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            out[e] = (np.where(n > 0, s / norm, np.nan), n)
    return out


def _grid(n):
    ms = averaging_factors("10-per-decade", n_samples=n, tau0=0.01, estimator="overlapping")
    # and the very last terms of every estimator
    return np.unique(np.concatenate([ms, [n // 3 - 1, n // 3, (n + 1) // 3, n // 2]]))


@pytest.mark.parametrize(
    "n, chunk, block",
    [
        (5_003, 64, 1024),  # every m by the row layout, a few columns of rows at a time
        (20_011, 1024, 3000),  # m <= 21 in lanes over 20 chunks, the rest in column blocks
        (20_011, 4096, 1 << 20),  # lanes up to m = 85, rows read whole
        (20_011, 1 << 22, 1 << 22),  # one chunk: the in-memory engine's lanes
    ],
)
def test_bounded_sums_equal_the_in_memory_engine(rng, n, chunk, block):
    y = _record(rng, n)
    ms = _grid(n)
    ref = allan_variances(y, ms, tau0=0.01, estimators=EST)
    totals, alphas = bounded_sums(
        y,
        ms,
        tau0=0.01,
        estimators=EST,
        segments=[(0, n)],
        alpha_segment=0,
        alpha_ms=ms,
        chunk=chunk,
        block=block,
    )
    got = _avar(totals, ms, 0.01)
    for e in EST:
        np.testing.assert_array_equal(got[e][1], ref[e][1])
        ok = ref[e][1] > 0
        np.testing.assert_allclose(got[e][0][ok], ref[e][0][ok], rtol=RTOL, atol=0)
        assert np.isnan(got[e][0][~ok]).all()
    # the noise exponents: the same decisions on the same block edges
    np.testing.assert_array_equal(alphas, alphas_from_phase(phase(y, 0.01), ms))


def test_bounded_sums_pool_segments_like_the_in_memory_engine(rng):
    # a log split at gaps: segments of very different lengths, one too short for long taus,
    # one of a single sample (skipped by both)
    n = 30_000
    y = _record(rng, n)
    segs = [(0, 17_003), (17_010, 17_011), (17_020, 18_000), (18_500, n)]
    ms = averaging_factors("10-per-decade", n_samples=17_003, tau0=0.01, estimator="modified")
    ref = allan_variances(y, ms, tau0=0.01, estimators=EST, segments=segs)
    totals, _ = bounded_sums(
        y, ms, tau0=0.01, estimators=EST, segments=segs, chunk=512, block=4000, threads=False
    )
    got = _avar(totals, ms, 0.01)
    for e in EST:
        np.testing.assert_array_equal(got[e][1], ref[e][1])
        ok = ref[e][1] > 0
        np.testing.assert_allclose(got[e][0][ok], ref[e][0][ok], rtol=RTOL, atol=0)


def test_overlapping_alone_and_a_huge_offset(rng):
    # 1e3 offset on 1e-3 noise: ten decimal digits lost without the mean removal
    n = 9_001
    y = _record(rng, n, offset=1e3)
    ms = _grid(n)
    ref = allan_variances(y, ms, tau0=0.01, estimators=("overlapping",))
    totals, _ = bounded_sums(
        y, ms, tau0=0.01, estimators=("overlapping",), segments=[(0, n)], chunk=700, block=2000
    )
    got = _avar(totals, ms, 0.01)["overlapping"]
    np.testing.assert_allclose(got[0], ref["overlapping"][0], rtol=RTOL, atol=0)


def test_allan_curves_out_of_core_equal_in_memory(rng, tmp_path, monkeypatch):
    import imu_model.allan.bounded as bounded

    n = 40_000
    samples = np.column_stack([_record(rng, n), _record(rng, n, offset=9.81)])
    log = ImuLog(
        samples=samples,
        axes=("gyro_x", "accel_z"),
        sample_rate_hz=100.0,
        segments=((0, 25_000), (25_003, n)),
    )
    monkeypatch.setattr(bounded, "DEFAULT_CHUNK", 2048)
    monkeypatch.setattr(bounded, "DEFAULT_BLOCK", 4096)
    ref = allan_curves(log, estimators=EST, out_of_core=False)
    got = allan_curves(log, estimators=EST, out_of_core=True, scratch_dir=tmp_path)
    for axis in log.axes:
        for e in EST:
            a, b = got.get(axis, e), ref.get(axis, e)
            np.testing.assert_array_equal(a.m, b.m)
            np.testing.assert_allclose(a.avar, b.avar, rtol=RTOL, atol=0)
            np.testing.assert_array_equal(a.alpha, b.alpha)
            np.testing.assert_allclose(a.edf, b.edf, rtol=1e-15)
    assert list(tmp_path.iterdir()) == []  # the scratch folder is gone


def test_scratch_folder_removed_on_an_error_and_on_ctrl_c(rng, tmp_path, monkeypatch):
    import imu_model.allan.bounded as bounded

    y = _record(rng, 5000)
    ms = np.array([1, 2, 100, 1000])
    seen = []

    def boom(*args, **kwargs):
        seen.append(sorted(p.name for p in tmp_path.rglob("*")))
        raise KeyboardInterrupt

    monkeypatch.setattr(bounded, "_rows", boom)
    with pytest.raises(KeyboardInterrupt):
        bounded_sums(
            y,
            ms,
            tau0=0.01,
            estimators=EST,
            segments=[(0, 5000)],
            scratch_dir=tmp_path,
            chunk=1024,
            threads=False,
        )
    assert seen and any("phase" in name for name in seen[0])  # there was a phase file ...
    assert list(tmp_path.iterdir()) == []  # ... and nothing is left


def test_scratch_dir_not_writable_or_missing_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="^scratch_dir .* does not exist") as exc:
        Scratch(tmp_path / "nowhere")
    assert exc.value.param == "scratch_dir"
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    target = locked
    if os.access(locked, os.W_OK):  # root ignores the mode, but not /sys
        if not os.path.isdir("/sys"):
            pytest.skip("running as a user who may write anywhere")
        target = "/sys"
    with pytest.raises(InputError, match="^scratch_dir .* cannot be written"):
        Scratch(target)
    locked.chmod(0o700)


def test_scratch_dir_full_is_an_input_error_before_any_work(tmp_path, monkeypatch):
    def full(fd, offset, length):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "posix_fallocate", full)
    with (
        Scratch(tmp_path) as s,
        pytest.raises(InputError, match=r"^scratch_dir .* is full: phase needs 0\.80 GB"),
    ):
        s.raw(100_000_000, "phase")
    assert list(tmp_path.iterdir()) == []


def _rss_file_kb() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("RssFile:"):
                return int(line.split()[1])
    pytest.skip("no RssFile in /proc/self/status")


def test_release_gives_pages_back_and_keeps_the_data(tmp_path):
    with Scratch(tmp_path) as s:
        cols = s.columns(2, 1 << 22, "columns")  # 2 x 32 MB
        before = _rss_file_kb()
        cols[1, :] = np.arange(1 << 22, dtype=np.float64)
        assert _rss_file_kb() - before > 30_000  # 32 MB written through the map: resident
        release(cols[1])
        assert _rss_file_kb() - before < 2_000  # given back ...
        np.testing.assert_array_equal(cols[1, ::4096], np.arange(0, 1 << 22, 4096))  # ... kept
        del cols


def test_block_means_of_a_mapped_column_give_its_pages_back(tmp_path):
    from imu_model.allan.blocks import block_means

    n = 1 << 22
    with Scratch(tmp_path) as s:
        cols = s.columns(1, n, "columns")  # 32 MB
        cols[0, :] = np.arange(n, dtype=np.float64)
        release(cols[0])
        before = _rss_file_kb()
        got = block_means(cols[0], [(0, n)], tau0=0.01, axis="gyro_x")
        assert _rss_file_kb() - before < 2_000  # read through the map and given back
        spb = got.samples_per_block
        want = np.arange(n // spb * spb, dtype=np.float64).reshape(-1, spb).mean(axis=1)
        np.testing.assert_array_equal(got.segments[0], want)
        del cols


# --------------------------------------------------------------------------- streaming readers


def _bits(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def test_readers_stream_into_scratch_with_the_same_bits(tmp_path, monkeypatch, rng):
    import gzip
    import hashlib

    import imu_model.io._npz as npz_reader
    from imu_model.io import _text
    from imu_model.io.logs import LogFormat, read_log

    # blocks of 4 KB: every column crosses many block and chunk seams
    monkeypatch.setattr(npz_reader, "_BLOCK", 4096)
    monkeypatch.setattr(_text, "_CHUNK", 4096)
    n = 5000
    cols = {
        "time": np.arange(n) * 0.01,
        "gyro_x": rng.normal(0, 1, n),
        "accel_z": rng.normal(9.81, 0.01, n),
    }
    np.savez(tmp_path / "plain.npz", **cols)
    np.savez_compressed(tmp_path / "packed.npz", **cols)
    np.savez(tmp_path / "ints.npz", **cols, gyro_y=np.arange(n, dtype=np.int32))
    text = "time,gyro_x,accel_z\n" + "".join(
        f"{t!r},{g!r},{a!r}\n" for t, g, a in zip(*(c.tolist() for c in cols.values()), strict=True)
    )
    (tmp_path / "a.csv").write_text(text)
    (tmp_path / "a.csv.gz").write_bytes(gzip.compress(text.encode()))
    scratch_root = tmp_path / "scratch"
    scratch_root.mkdir()
    fmt = LogFormat(gyro_unit="deg/s")  # scaled in place, in parts
    for name in ("plain.npz", "packed.npz", "ints.npz", "a.csv", "a.csv.gz"):
        path = tmp_path / name
        ref = read_log(path, fmt)
        with Scratch(scratch_root) as s:
            got = read_log(path, fmt, scratch=s)
            assert got.metadata["out_of_core"] is True
            assert got.metadata["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
            assert got.axes == ref.axes
            for axis in ref.axes:
                np.testing.assert_array_equal(_bits(got.column(axis)), _bits(ref.column(axis)))
            np.testing.assert_array_equal(_bits(got.time), _bits(ref.time))
        assert list(scratch_root.iterdir()) == []
        np.testing.assert_array_equal(_bits(got.column("gyro_x")), _bits(ref.column("gyro_x")))


def test_readers_in_scratch_refuse_what_they_refuse_in_memory(tmp_path):
    from imu_model.exceptions import LogFormatError
    from imu_model.io.logs import read_log

    g = np.zeros(10)
    g[7] = np.inf
    np.savez(tmp_path / "inf.npz", time=np.arange(10) * 0.01, gyro_x=g)
    np.savez_compressed(tmp_path / "inf_packed.npz", time=np.arange(10) * 0.01, gyro_x=g)
    for name in ("inf.npz", "inf_packed.npz"):
        with (
            Scratch(tmp_path) as s,
            pytest.raises(LogFormatError, match=r"array 'gyro_x' sample 7 is inf, not a finite"),
        ):
            read_log(tmp_path / name, scratch=s)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["inf.npz", "inf_packed.npz"]


# --------------------------------------------------------------------------- command line


def _log_file(tmp_path, rng, n=60_000):
    from imu_model.io.logs import write_log

    samples = np.column_stack([_record(rng, n), _record(rng, n, offset=9.81)])
    log = ImuLog(samples=samples, axes=("gyro_x", "accel_z"), sample_rate_hz=100.0)
    path = tmp_path / "log.npz"
    write_log(log, path)
    return path


def test_cli_analyze_out_of_core_equals_in_memory(cli, tmp_path, rng):
    import json

    path = _log_file(tmp_path, rng)
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    docs = {}
    for mode in ("never", "always"):
        out = tmp_path / f"{mode}.json"
        code, _, err = cli(
            "analyze",
            path,
            "--out-of-core",
            mode,
            "--scratch-dir",
            scratch,
            "-o",
            out,
            "--method",
            "overlapping,modified,standard",
            "-q",
            "--table",
            "none",
        )
        assert code == 0, err
        docs[mode] = json.loads(out.read_text())
    assert list(scratch.iterdir()) == []
    a, b = docs["never"]["axes"], docs["always"]["axes"]
    assert a.keys() == b.keys()
    for axis in a:
        for est in ("overlapping", "modified", "standard"):
            for key in ("adev", "edf", "ci_low", "ci_high"):
                x, y = np.array(a[axis][est][key], float), np.array(b[axis][est][key], float)
                np.testing.assert_allclose(y, x, rtol=RTOL, atol=0, err_msg=f"{axis} {est} {key}")
            for key in ("alpha", "n_terms", "m", "tau_s"):
                assert a[axis][est][key] == b[axis][est][key]


@pytest.mark.parametrize("where", ["missing", "file", "full"])
def test_cli_scratch_dir_unusable_is_one_error_line_exit_2(cli, tmp_path, rng, where, monkeypatch):
    path = _log_file(tmp_path, rng, n=5000)
    out = tmp_path / "a.json"
    scratch = tmp_path / "nowhere"
    if where == "file":
        scratch.write_text("")
    if where == "full":
        scratch.mkdir()

        def full(fd, offset, length):
            raise OSError(errno.ENOSPC, "No space left on device")

        monkeypatch.setattr(os, "posix_fallocate", full)
    code, stdout, err = cli(
        "generate" if where == "full" else "analyze",
        path,
        "--out-of-core",
        "always",
        "--scratch-dir",
        scratch,
        "-o",
        out,
        "-q",
    )
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --scratch-dir ")
    assert ("is full" in lines[0]) == (where == "full")
    assert not out.exists()
    if where == "full":
        assert list(scratch.iterdir()) == []
