"""`imu-model demo` runs the whole pipeline and finds the preset's truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from imu_model.io.documents import read_coefficients
from imu_model.io.noise_yaml import load_model
from imu_model.sim.presets import get_preset


@pytest.mark.slow
def test_demo_runs_the_pipeline_and_recovers_the_preset(cli, tmp_path):
    out = tmp_path / "demo"
    # a shorter log than the default 2 h keeps the test fast; N stays precise
    code, stdout, err = cli("demo", "--out", out, "--duration", "1800", "-q")
    assert code == 0, err
    for name in ("log.npz", "analysis.json", "adev.png", "coefficients.yaml", "noise.yaml",
                 "report/report.md", "kalibr_imu.yaml", "openvins_imu.yaml", "vins_imu.yaml",
                 "imu_params.m", "noise.json"):  # fmt: skip
        assert (out / name).stat().st_size > 0, name
    preset = get_preset("consumer-mems")
    coeffs = read_coefficients(out / "coefficients.yaml")
    analysis = json.loads((out / "analysis.json").read_text())
    assert analysis["n_samples"] == 180_000
    for axis, terms in preset.axes.items():
        n = coeffs.axes[axis].noise_density
        truth = terms.effective_noise_density(preset.sample_rate_hz)
        # 180,000 samples: the relative sd of N from the white region is ~ 1/sqrt(2 EDF) << 1 %;
        # 2 % leaves room for the fit's use of the curve near the flicker corner
        assert abs(n.value / truth - 1) < 0.02, (axis, n.value, truth)
        assert n.ci95[0] < n.value < n.ci95[1]
    model = load_model(out / "noise.yaml")
    assert set(model.triads) == {"gyro", "accel"}
    d = model.discretize(0.01, sensor="gyro")
    assert np.all(np.linalg.eigvalsh(d.Qd) > -1e-30)
    assert "identified (95 % interval) against the preset's truth" in stdout
    assert "noise_density" in stdout and "deg/sqrt(h)" in stdout
    # the model validated against the log it came from (issue 5): a fresh realization of
    # the truth is not needed; the model's own log must sit inside its simulated envelope
    validation = json.loads((out / "validation.json").read_text())
    assert validation["schema"].startswith("imu_model.validation")
    assert set(validation["axes"]) == set(preset.axes)
    assert validation["passed"], validation["failed_axes"]
    assert (out / "report" / "validation.png").stat().st_size > 0
    report = (out / "report" / "report.md").read_text()
    # half an hour is short for the bias terms on some axes: the verdict then lists the
    # warnings under it ("**Result: PASS, with N warnings:**")
    assert "## Validation by simulation" in report and "**Result: PASS" in report


# ---- hardening (CLI sweep): every refusal is exit 2 before anything is written ----------


def test_demo_refuses_a_duration_the_memory_cannot_hold(cli, tmp_path, monkeypatch):
    import imu_model._scratch
    from imu_model.cli.cmd_demo import demo_peak_bytes

    # 100 MB available: the demo may use 50 MB; the default 2 h (720,000 samples of 6 axes)
    # needs 720,000 x (8 x 7 + 96) bytes = 109 MB
    monkeypatch.setattr(imu_model._scratch, "memory_available", lambda: 100_000_000)
    assert demo_peak_bytes(720_000, 6) == 720_000 * 152
    out = tmp_path / "d"
    code, _, err = cli("demo", "--out", out, "-q")
    assert code == 2
    assert err.startswith("error: --duration 2 h is too long for this machine")
    # the longest that fits: 50e6 // 152 = 328,947 samples = 3289 s at 100 Hz, said as a
    # duration the option reads
    assert "about 0.109 GB (152 bytes per sample, 720,000 samples of 6 axes)" in err
    assert "half of the 0.1 GB of memory available; at most 54min fits" in err
    assert err.count("\n") == 1 and "internal" not in err
    assert list(tmp_path.iterdir()) == []  # refused before the folder was made


@pytest.mark.parametrize(
    ("duration", "phrase"),
    [
        ("1e300", "error: --duration 2.778e+296 h is too long for this machine"),
        ("1e-300", "error: --duration must be at least 1 s (100 samples at 100 Hz"),
        ("0.5", "error: --duration must be at least 1 s (100 samples at 100 Hz"),
    ],
)
def test_demo_words_an_unusable_duration_as_the_option(cli, tmp_path, duration, phrase):
    code, _, err = cli("demo", "--out", tmp_path / "d", "--duration", duration, "-q")
    assert code == 2 and err.startswith(phrase), err
    assert "n_samples" not in err and "internal" not in err
    assert list(tmp_path.iterdir()) == []


def test_simulate_log_checks_the_duration_it_is_given():
    from imu_model import NoiseTerms
    from imu_model.exceptions import InputError
    from imu_model.sim.generators import simulate_log

    terms = {"gyro_x": NoiseTerms(noise_density=1e-3)}
    for bad, phrase in ((1e-300, "at least one sample period (0.01 s at 100 Hz)"),
                        (float("nan"), "positive finite"), (-1.0, "positive finite")):  # fmt: skip
        with pytest.raises(InputError, match=r"^duration_s must be") as exc:
            simulate_log(terms, sample_rate_hz=100.0, duration_s=bad)
        assert exc.value.param == "duration_s" and phrase in str(exc.value)
    # 0.015 s at 100 Hz rounds to 2 samples: the one-sample bound is on the rounded count
    assert simulate_log(terms, sample_rate_hz=100.0, duration_s=0.015).n_samples == 2


def test_a_negative_seed_is_refused_where_the_generator_is_made(cli, tmp_path):
    from imu_model import NoiseTerms
    from imu_model._random import as_generator
    from imu_model.exceptions import InputError
    from imu_model.sim.generators import simulate_log

    code, _, err = cli("demo", "--out", tmp_path / "d", "--seed", "-1", "--duration", "300")
    assert code == 2 and err == "error: --seed must be a non-negative integer seed; got -1\n"
    assert list(tmp_path.iterdir()) == []
    terms = {"gyro_x": NoiseTerms(noise_density=1e-3)}
    for bad in (-1, np.int64(-5), [3, -1], 1.5, "7", True):
        with pytest.raises(InputError, match=r"^rng must be a non-negative integer seed") as exc:
            simulate_log(terms, sample_rate_hz=100.0, n_samples=10, rng=bad)
        assert exc.value.param == "rng"
    # what numpy takes is taken unchanged: the same seed gives the same stream
    g = np.random.default_rng(4)
    assert as_generator(g) is g
    for seed in (0, 2**64, [1, 2]):
        assert as_generator(seed).random() == np.random.default_rng(seed).random()


def test_demo_out_that_is_a_file_is_refused(cli, tmp_path):
    f = tmp_path / "l2000.csv"
    f.write_text("t,gyro_x\n")
    code, _, err = cli("demo", "--out", f, "--duration", "300", "-q")
    assert code == 2 and "--out" in err and "is a file, not a folder" in err, err
    code, _, err = cli("demo", "--out", f / "x", "--duration", "300", "-q")
    assert code == 2 and f"{str(f)!r} is a file, not a folder" in err, err
    assert f.read_text() == "t,gyro_x\n" and sorted(tmp_path.iterdir()) == [f]


def test_a_demo_that_fails_midway_leaves_no_folder(cli, tmp_path, monkeypatch):
    import imu_model.pipeline
    from imu_model.exceptions import InsufficientDataError

    def refuse(*args, **kwargs):  # a step after the log is written refuses
        raise InsufficientDataError("refused for the test")

    monkeypatch.setattr(imu_model.pipeline, "generate_model", refuse)
    out = tmp_path / "new" / "demo"
    code, _, err = cli("demo", "--out", out, "--duration", "2", "-q")
    assert (code, err) == (2, "error: refused for the test\n")
    # neither the staged folder (which held log.npz) nor the parent made for it is left
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "kept").mkdir()
    code, _, _ = cli("demo", "--out", tmp_path / "kept", "--duration", "2", "-q")
    assert code == 2 and list(tmp_path.iterdir()) == [tmp_path / "kept"]
    assert list((tmp_path / "kept").iterdir()) == []


@pytest.mark.slow
def test_a_short_demo_completes_without_the_exports_that_need_a_random_walk(cli, tmp_path):
    out = tmp_path / "d"
    out.mkdir()
    (out / "kalibr_imu.yaml").write_text("from an earlier run\n")  # would contradict the model
    (out / "mine.txt").write_text("kept\n")
    code, stdout, err = cli("demo", "--out", out, "--duration", "60", "-q")
    assert code == 0, err
    assert "not written: kalibr_imu.yaml, openvins_imu.yaml, vins_imu.yaml: the gyro axes have" in (
        stdout
    )
    names = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert names == sorted(
        ["log.npz", "analysis.json", "adev.png", "coefficients.yaml", "noise.yaml",
         "validation.json", "imu_params.m", "noise.json", "mine.txt"]
        + [f"report/{n}" for n in ("report.md", "validation.png", "adev_gyro.png",
                                   "mdev_gyro.png", "adev_accel.png", "mdev_accel.png")]
    )  # fmt: skip
    assert [p.name for p in tmp_path.iterdir()] == ["d"]  # no staging folder left
    assert stdout.rstrip().endswith("imu_params.m, noise.json")
