"""Hostile and broken inputs through the real command line (issue 17).

Every reader gets malformed inputs from the generators of ``tests/fuzz_inputs.py``
(drawn by hypothesis from seeded families) and the contract is asserted on
:func:`imu_model.cli.main`, the entry point of ``imu-model``: bad input exits 2 with one
last ``error:`` line and no traceback, nothing is written or modified, exit 1 never
happens (it belongs to validate's mismatch), no numpy warning reaches the user (pytest
turns warnings into errors, which the CLI would report as exit 3), and no case runs
longer than its timeout.  The default tier draws a few cases per family (a few
seconds in all); ``--full`` draws many more and adds the heavy ones (a 3.5 GiB zip bomb,
``/dev/zero`` as a document).  ``benchmarks/fuzz_campaign.py`` runs the same cases in
subprocesses and prints the outcome table.
"""

from __future__ import annotations

import contextlib
import io
import random
import shutil
import signal
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.fuzz_inputs import (
    FAMILIES,
    Outcome,
    classify,
    make_base,
    pre_commands,
    prepare,
    snapshot,
)

#: Seconds a case may take in-process before it counts as a hang.
TIMEOUT_S = 20


class _Hang(BaseException):
    """Raised by the alarm; a BaseException, so the CLI's catch-all does not swallow it."""


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    return make_base(tmp_path_factory.mktemp("fuzz-base"))


def _run(argv: list[str]) -> Outcome:
    from imu_model.cli import main

    err, out = io.StringIO(), io.StringIO()

    def alarm(signum, frame):
        raise _Hang

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(TIMEOUT_S)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                code = main(argv)
            except SystemExit as exc:  # argparse
                code = exc.code if isinstance(exc.code, int) else 2
    except _Hang:
        return Outcome(None, err.getvalue(), hang=True)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    return Outcome(code, err.getvalue())


def _check(family: str, seed: int, base: Path, *, heavy: bool) -> None:
    case = FAMILIES[family](random.Random(seed), base)
    if case.heavy and not heavy:
        return
    folder = Path(tempfile.mkdtemp(prefix="fuzz-"))
    try:
        argv = prepare(case, folder, base)
        for pre in pre_commands(case, folder):
            assert _run(pre).code == 0, pre
        before = snapshot(folder)
        out = _run(argv)
        verdict = classify(case, out, before, snapshot(folder), folder)
        assert verdict == "clean", (
            f"{family} / {case.name} (seed {seed}): {verdict}, exit {out.code}\n"
            f"argv: {argv}\nstderr:\n{out.stderr[-2000:]}"
        )
        assert out.code != 1
    finally:
        shutil.rmtree(folder, ignore_errors=True)


#: Families whose cases run a whole analysis or identification when a value passes (seconds
#: each): fewer draws in the default tier.
_EXPENSIVE = {"log values", "log time", "export text", "output = input", "option values"}
_LIGHT = [f for f in FAMILIES if f != "npz bomb"]
_FAST = settings(
    max_examples=3,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
_FULL = settings(
    max_examples=30,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@pytest.mark.parametrize("family", [f for f in _LIGHT if f not in _EXPENSIVE])
@_FAST
@given(seed=st.integers(0, 2**32 - 1))
def test_malformed_documents_are_refused_cleanly(base, family, seed):
    _check(family, seed, base, heavy=False)


@pytest.mark.parametrize("family", sorted(_EXPENSIVE))
@settings(_FAST, max_examples=2)
@given(seed=st.integers(0, 2**32 - 1))
def test_malformed_logs_options_and_outputs(base, family, seed):
    _check(family, seed, base, heavy=False)


@pytest.mark.slow
@pytest.mark.parametrize("family", _LIGHT)
@_FULL
@given(seed=st.integers(0, 2**32 - 1))
def test_many_malformed_inputs(base, family, seed):
    _check(family, seed, base, heavy=True)


@pytest.mark.slow
def test_a_zip_bomb_is_refused_from_its_header(base):
    # 3.5 GiB of zeros in 3.5 MB: refused before one block is inflated
    _check("npz bomb", 0, base, heavy=True)


# ----------------------------------------------------------------------------- fixed facts


def _refusal(out: Outcome) -> str:
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert out.code == 2 and lines and lines[-1].startswith("error:"), out
    assert "Traceback" not in out.stderr
    return lines[-1]


def test_an_alias_bomb_is_refused_within_the_budget(tmp_path):
    from imu_model.exceptions import ConfigError
    from imu_model.io.schema import MAX_ALIASES, parse_yaml
    from tests.fuzz_inputs import _bomb

    (tmp_path / "fmt.yaml").write_bytes(_bomb())
    log = tmp_path / "log.csv"
    log.write_text("# sample_rate_hz: 50\ngyro_x\n" + "0.1\n-0.1\n" * 100)
    line = _refusal(_run(["analyze", str(log), "--log-format", str(tmp_path / "fmt.yaml")]))
    assert "alias bomb" in line
    many = "".join(f"k{i}: *x\n" for i in range(MAX_ALIASES + 1))
    with pytest.raises(ConfigError, match="aliases"):
        parse_yaml("a: &x 1\n" + many, "t")
    # a few shared blocks are fine
    assert parse_yaml("a: &x [1, 2]\nb: *x\nc: *x\n", "t") == {
        "a": [1, 2],
        "b": [1, 2],
        "c": [1, 2],
    }


def test_an_exponent_without_a_decimal_point_is_a_number():
    # YAML 1.1 (PyYAML) reads 1e-3 as the string '1e-3': a rate_hz or dt written so was
    # refused as "must be a number; got '1e300'"
    from imu_model.io.schema import parse_yaml

    doc = parse_yaml("a: 1e3\nb: -2.5E-4\nc: 1.0e-05\nd: 12\ne: 1e\nf: .5e1\n", "t")
    assert doc == {"a": 1000.0, "b": -0.00025, "c": 1e-05, "d": 12, "e": "1e", "f": 5.0}
    assert isinstance(doc["a"], float)


def test_non_regular_files_are_refused_without_blocking(tmp_path, base):
    import os

    fifo = tmp_path / "noise.yaml"
    os.mkfifo(fifo)
    line = _refusal(_run(["export", str(fifo), "--format", "json", "-o", str(tmp_path / "e")]))
    assert "FIFO" in line
    line = _refusal(_run(["export", "/dev/zero", "--format", "json", "-o", str(tmp_path / "e")]))
    assert "character device" in line
    line = _refusal(_run(["analyze", str(fifo)]))
    assert "FIFO" in line or "not a file" in line


def test_npz_members_are_judged_from_their_headers(tmp_path):
    import numpy as np

    from tests.fuzz_inputs import _npy, _npy_header, _npz

    ok = {f"gyro_{a}": _npy(np.zeros(200)) for a in "yz"}
    cases = {
        "object": _npy(np.array([1.0, "x"], dtype=object)),
        "huge": _npy_header("(1000000000000,)") + b"\0" * 64,
        "negative": _npy_header("(-5,)") + b"\0" * 64,
        "text": _npy(np.array(["1.0"] * 200)),
    }
    for name, member in cases.items():
        p = tmp_path / f"{name}.npz"
        p.write_bytes(_npz({**ok, "gyro_x": member, "sample_rate_hz": _npy(np.array(50.0))}))
        line = _refusal(_run(["analyze", str(p), "-o", str(tmp_path / "o.json")]))
        assert "gyro_x" in line and "array" in line, line
        assert not (tmp_path / "o.json").exists()


def test_a_port_that_is_a_regular_file_is_never_opened(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    for port in (str(victim), f"spy://loop://?file={victim}"):
        line = _refusal(
            _run(["capture", "--port", port, "-o", str(tmp_path / "c.csv"), "--duration", "1s"])
        )
        assert "port" in line
        assert victim.read_text() == "precious\n"
        assert not (tmp_path / "c.csv").exists()


def test_columns_outside_float64_squares_are_refused(tmp_path):
    import numpy as np

    from tests.fuzz_inputs import _columns, _csv

    cols = _columns(1000)
    for scale, word in ((1e-300, "underflow"), (1e306, "overflow")):
        p = tmp_path / "v.csv"
        p.write_bytes(_csv({k: scale * v for k, v in cols.items()}))
        assert word in _refusal(_run(["analyze", str(p), "-o", str(tmp_path / "o.json")]))
    p.write_bytes(_csv({k: v[:10] for k, v in cols.items()}))
    assert "at least 100" in _refusal(_run(["analyze", str(p)]))
    # a constant axis is left out with a warning, the others analysed (no ADEV of 0.0)
    cols["gyro_x"] = np.full(1000, 0.25)
    p.write_bytes(_csv(cols))
    out = _run(["analyze", str(p), "-o", str(tmp_path / "o.json")])
    assert out.code == 0 and "gyro_x" in out.stderr and "warning:" in out.stderr


def test_a_sawtooth_time_column_is_refused_quickly(tmp_path):
    import time

    import numpy as np

    from tests.fuzz_inputs import _columns, _csv

    n = 70_000
    p = tmp_path / "t.csv"
    p.write_bytes(_csv(_columns(n), rate=None, time=(np.arange(n) % 7) / 50.0))
    t0 = time.process_time()
    line = _refusal(_run(["analyze", str(p), "--gaps", "split"]))
    assert "segments" in line and time.process_time() - t0 < 10


def test_non_finite_models_are_never_written(tmp_path, base):
    import yaml

    doc = yaml.safe_load((base / "coefficients.yaml").read_text())
    for key, value in (("sample_rate_hz", 1e300), ("tau_of_minimum_s", float("nan"))):
        d = yaml.safe_load((base / "coefficients.yaml").read_text())
        if key == "sample_rate_hz":
            d[key] = value
        else:
            next(iter(d["axes"].values()))[key] = value
        p = tmp_path / "c.yaml"
        p.write_text(yaml.safe_dump(d))
        out = tmp_path / "n.yaml"
        _refusal(_run(["generate", str(p), "-o", str(out), "--no-validate"]))
        assert not out.exists()
    assert doc["schema"] == "imu_model.coefficients/1"


def test_an_error_message_stays_one_line(tmp_path):
    out = _run(["analyze", "x\ny.csv"])
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert out.code == 2 and len(lines) == 1 and "\\n" in lines[0], out.stderr
