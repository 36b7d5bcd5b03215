"""Issue 16: Gauss-Markov biases identified as what they are, through the command line.

`generate --bias-model auto|flicker|gauss-markov`, `fit --gauss-markov auto`, a GM whose Tc
is beyond the log modelled as a random walk with a note, and `from-datasheet` with a GM
sigma and correlation time.  Logs are seeded simulations (white noise drawn independently
of the model's own discrete GM, :func:`imu_model.sim.generators.simulate_log`).
"""

from __future__ import annotations

import math

import pytest

from imu_model.io.documents import read_coefficients
from imu_model.io.logs import write_log
from imu_model.io.noise_yaml import load_model
from imu_model.sim.generators import NoiseTerms, simulate_log
from imu_model.units import DEG_PER_H, UG

#: 10 Hz, 2 h, N + one GM with Tc = 30 s (240 Tc): sigma and Tc are well determined.
GM_TRUTH = NoiseTerms(noise_density=1e-3, gauss_markov=((2e-3, 30.0),))
#: The same length with a flicker floor instead.
FLICKER_TRUTH = NoiseTerms(noise_density=1e-3, bias_instability=3e-4)


def _log(tmp_path, terms, name="log.npz", seed=1, duration=7200.0):
    log = simulate_log({"gyro_x": terms}, sample_rate_hz=10.0, duration_s=duration, rng=seed)
    path = tmp_path / name
    write_log(log, path)
    return path


@pytest.mark.slow
def test_generate_bias_model_auto_makes_one_gm_state_of_a_gm_sensor(cli, tmp_path):
    src = _log(tmp_path, GM_TRUTH)
    out = tmp_path / "noise.yaml"
    code, stdout, err = cli("generate", src, "-o", out, "-q")
    assert code == 0, err
    m = load_model(out)
    (g,) = m.axis("gyro_x").gauss_markov
    # one identified GM with its own sigma and Tc (not the flicker rule's B -> GM)
    assert g.origin == "identified"
    assert m.axis("gyro_x").flicker is None
    # 240 Tc: the benchmark's median errors there are a few % (sigma) and ~10 % (Tc); these
    # bounds are 3-4 x that, so a correct fit of this seed cannot miss them by chance
    assert g.sigma == pytest.approx(2e-3, rel=0.15)
    assert g.tc == pytest.approx(30.0, rel=0.4)
    chosen = m.provenance["analysis"]["bias_model"]["gyro_x"]
    # chosen by the likelihood of the block means, the random walk clearly worse
    assert chosen["model"] == "gauss-markov" and "N + GM has the smallest" in chosen["reason"]
    assert "its random-walk limit is worse by" in chosen["reason"]
    # the same choice in coefficients.yaml, when fit writes it
    coeffs = tmp_path / "coefficients.yaml"
    code, stdout, err = cli("fit", src, "-o", coeffs, "--gauss-markov", "auto", "-q")
    assert code == 0, err
    c = read_coefficients(coeffs).axes["gyro_x"]
    assert c.diagnostics["bias_model"] == "gauss-markov"
    assert c.gauss_markov[0].sigma.value == pytest.approx(g.sigma, rel=1e-12)


@pytest.mark.slow  # a few seconds: the full tier (pytest --full)
def test_generate_bias_model_flicker_keeps_the_flicker_rule(cli, tmp_path):
    # --bias-model flicker is today's route: B, then the single-GM rule (Tc = tau_min/1.893);
    # and auto on a flicker sensor picks flicker and gives the very same numbers
    src = _log(tmp_path, FLICKER_TRUTH)
    out_f, out_a = tmp_path / "flicker.yaml", tmp_path / "auto.yaml"
    assert cli("generate", src, "-o", out_f, "--bias-model", "flicker", "-q")[0] == 0
    code, _, err = cli("generate", src, "-o", out_a, "--bias-model", "auto", "-q")
    assert code == 0, err
    mf, ma = load_model(out_f).axis("gyro_x"), load_model(out_a).axis("gyro_x")
    assert mf.flicker is not None and mf.gauss_markov[0].origin == "bias_instability"
    assert [(g.sigma, g.tc) for g in ma.gauss_markov] == [(g.sigma, g.tc) for g in mf.gauss_markov]
    assert ma.noise_density == mf.noise_density
    assert "bias_model" not in load_model(out_f).provenance["analysis"]
    assert load_model(out_a).provenance["analysis"]["bias_model"]["gyro_x"]["model"] == "flicker"


@pytest.mark.slow
def test_gm_beyond_the_log_becomes_a_random_walk_with_a_note(cli, tmp_path):
    # Tc = 1e6 s, 140 x the 2 h log: at the measured taus it is a random walk with
    # K^2 = 2 sigma^2 / Tc; asked for a GM, generate models K and says why
    k, tc = 3e-5, 1e6
    src = _log(
        tmp_path, NoiseTerms(noise_density=1e-3, gauss_markov=((k * math.sqrt(tc / 2), tc),))
    )
    out = tmp_path / "noise.yaml"
    code, stdout, err = cli("generate", src, "-o", out, "--bias-model", "gauss-markov", "-q")
    assert code == 0, err
    a = load_model(out).axis("gyro_x")
    assert a.gauss_markov == () and a.bias_random_walk == pytest.approx(k, rel=0.25)
    assert "indistinguishable from a rate random walk" in stdout


def test_bias_model_bad_input(cli, tmp_path):
    src = _log(tmp_path, GM_TRUTH, duration=600.0)
    code, _, err = cli("generate", src, "-o", tmp_path / "n.yaml", "--bias-model", "gm")
    assert code == 2 and "--bias-model" in err and not (tmp_path / "n.yaml").exists()
    code, _, err = cli("fit", src, "--gauss-markov", "many")
    assert code == 2 and "--gauss-markov" in err


def test_from_datasheet_gauss_markov_bias(cli, tmp_path):
    out = tmp_path / "noise.yaml"
    code, stdout, err = cli(
        "from-datasheet", "--rate", "100", "-o", out,
        "--gyro-arw", "0.2 deg/sqrt(h)", "--gyro-gm-sigma", "3 deg/h", "--gyro-gm-tc", "300 s",
        "--accel-vrw", "60 ug/sqrt(Hz)", "--accel-gm-sigma", "50 ug", "--accel-gm-tc", "2 min",
    )  # fmt: skip
    assert code == 0, err
    m = load_model(out)
    (gg,), (ga,) = m.axis("gyro_z").gauss_markov, m.axis("accel_x").gauss_markov
    assert (gg.sigma, gg.tc) == (pytest.approx(3 * DEG_PER_H, rel=1e-15), 300.0)
    assert (ga.sigma, ga.tc) == (pytest.approx(50 * UG, rel=1e-15), pytest.approx(120.0))
    assert m.axis("gyro_x").flicker is None and m.axis("gyro_x").bias_random_walk is None
    # the discrete GM of the filter: phi = exp(-dt/Tc), q = sigma^2 (1 - phi^2) (exact)
    d = m.discretize(0.01, sensor="gyro")
    i = d.state_names.index("gyro_x_bias_gm1")
    phi = math.exp(-0.01 / 300.0)
    assert d.Phi[i, i] == pytest.approx(phi, rel=1e-12)
    assert d.Qd[i, i] == pytest.approx((3 * DEG_PER_H) ** 2 * (1 - phi**2), rel=1e-9)
    # sigma without Tc is refused, naming the options
    code, _, err = cli(
        "from-datasheet", "--rate", "100", "-o", tmp_path / "n.yaml",
        "--gyro-arw", "0.2 deg/sqrt(h)", "--gyro-gm-sigma", "3 deg/h",
    )  # fmt: skip
    assert code == 2 and "--gyro-gm-sigma and --gyro-gm-tc go together" in err
