"""The noise model: term mapping (docs/theory.md §6.1-6.4), Allan kernels, GM fits, Monte Carlo,
interop."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from imu_model.exceptions import FitError, InputError
from imu_model.identify.coefficients import (
    AxisCoefficients,
    Estimate,
    GaussMarkovEstimate,
    NoiseCoefficients,
)
from imu_model.identify.datasheet import (
    DatasheetFigures,
    datasheet_coefficients,
    density_to_two_sided,
    parse_quantity,
)
from imu_model.model.build import build_model
from imu_model.model.flicker import GM_AUTO_WORST_RATIO, fit_flicker_gm, gm_from_bias_instability
from imu_model.model.noise_model import (
    DT_TC_RATIO,
    AxisModel,
    GaussMarkovState,
    Inflation,
    TriadModel,
)
from imu_model.names import term_unit
from imu_model.theory import gauss_markov_mvar, gauss_markov_peak, gm_curve, term_curve
from imu_model.units import (
    DEG_PER_H,
    DEG_PER_H2,
    DEG_PER_H_PER_SQRT_H,
    DEG_PER_SQRT_H,
    UG,
    customary,
)


def est(axis, term, value, tau_range=None):
    return Estimate(
        value=value,
        ci95=(0.9 * value, 1.1 * value),
        unit=term_unit(axis, term),
        tau_range=tau_range,
    )


def gyro_axis(axis="gyro_x", *, n=2e-4, b=3e-5, k=2e-6, q=None, r=None, tmin=100.0, gms=()):
    return AxisCoefficients(
        axis=axis,
        quantization=None if q is None else est(axis, "quantization", q, (0.01, 0.1)),
        noise_density=None if n is None else est(axis, "noise_density", n, (0.02, 10.0)),
        bias_instability=None if b is None else est(axis, "bias_instability", b, (20.0, 400.0)),
        bias_random_walk=None if k is None else est(axis, "bias_random_walk", k, (500.0, 3000.0)),
        rate_ramp=None if r is None else est(axis, "rate_ramp", r),
        gauss_markov=tuple(
            GaussMarkovEstimate(
                sigma=est(axis, "bias_instability", s), tc=Estimate(value=t, ci95=(t, t), unit="s")
            )
            for s, t in gms
        ),
        tau_of_minimum=tmin,
    )


def coeffs(*axes, rate=100.0, estimator="overlapping"):
    return NoiseCoefficients(
        sample_rate_hz=rate, estimator=estimator, axes={a.axis: a for a in axes}
    )


# ----------------------------------------------------------------------------- Allan kernels


def test_gm_peak_constants_match_theory():
    # docs/theory.md §0.4 / §3.1-3.2: AVAR peak at 1.8926 Tc, ADEV 0.6174 sigma;
    # MVAR 1.5647 Tc, MDEV 0.5099 sigma.
    x, dev = gauss_markov_peak("overlapping")
    assert x == pytest.approx(1.8926, abs=5e-5) and dev == pytest.approx(0.61736, abs=5e-5)
    x, dev = gauss_markov_peak("modified")
    assert x == pytest.approx(1.5647, abs=5e-5) and dev == pytest.approx(0.50994, abs=5e-5)
    assert gauss_markov_peak("standard") == gauss_markov_peak("overlapping")


def _gm_gamma(t, sigma, tc):
    # docs/theory.md §2.4: generalized autocovariance of the integrated GM.
    t = np.abs(t)
    return -(sigma**2) * (tc * t + tc**2 * np.exp(-t / tc))


def _quadratic(c, tau0, sigma, tc):
    idx = np.arange(len(c))
    return c @ _gm_gamma((idx[:, None] - idx[None, :]) * tau0, sigma, tc) @ c


@pytest.mark.parametrize("x", [0.003, 0.3, 0.7, 2.0, 10.0])
def test_gm_avar_equals_exact_quadratic_form(x):
    # The AVAR of the exactly integrated GM sampled every tau0 = tau/m is c^T Gamma c / (2 tau^2)
    # for every m (docs/theory.md §2.4), an independent route to the IEEE 952 closed form.
    # Precision of the quadratic form: it cancels terms of size Tc^2 down to ~x^3 Tc^2,
    # so ~1e-16/x^3 relative; 1e-6 is met for x >= 0.003.
    tc, sigma = 2.0, 0.7
    for m in (1, 3, 10):
        tau = x * tc
        c = np.zeros(2 * m + 1)
        c[[0, m, 2 * m]] = [1.0, -2.0, 1.0]
        exact = _quadratic(c, tau / m, sigma, tc) / (2 * tau**2)
        assert float(
            gm_curve(sigma, tc, estimator="overlapping", tau0=tau / m, tau=[tau])[0]
        ) == pytest.approx(exact, rel=1e-6)


@pytest.mark.parametrize("x", [0.1, 1.0, 3.0, 10.0])
def test_gm_mvar_is_exact_and_its_closed_form_the_continuous_limit(x):
    # MVAR closed form of docs/theory.md §3.2 is the m -> infinity limit of
    # c_M^T Gamma c_M / (2 m^2 tau^2); the finite-m difference falls like 1/m^2
    # (measured 0.26-1.1 / m^2 at these x): bound 1/m^2.
    tc, sigma = 1.0, 1.3
    tau = x * tc
    errs = []
    for m in (5, 50, 200):
        cA = np.zeros(2 * m + 1)
        cA[[0, m, 2 * m]] = [1.0, -2.0, 1.0]
        c = np.convolve(np.ones(m), cA)
        exact = _quadratic(c, tau / m, sigma, tc) / (2 * m * m * tau**2)
        # the one home of the curve is exact at every m ...
        got = float(gm_curve(sigma, tc, estimator="modified", tau0=tau / m, m=[m])[0])
        assert got == pytest.approx(exact, rel=1e-9)
        # ... and the continuous closed form it uses beyond m = 256 converges like 1/m^2
        err = abs(float(gauss_markov_mvar(sigma, tc, [tau])[0]) / exact - 1)
        assert err <= 1.0 / m**2
        errs.append(err)
    assert errs[0] > errs[1] > errs[2]


def test_term_kernels_ratio_table():
    # docs/theory.md §3.3: MVAR/AVAR of white rate (m^2+1)/(2m^2) and of rate RW
    # (33m^4+5m^2+2)/(40m^4), exact at every m; quantization 1/m; flicker 0.6746 asymptote.
    tau0 = 0.01
    table = {
        1: (1.0, 1.0),
        2: (0.6250, 0.859375),
        3: (0.5556, 0.8395),
        10: (0.5050, 0.8263),
        128: (0.5000, 0.8250),
    }
    for m, (rn, rk) in table.items():
        tau = np.array([m * tau0])
        ratio = lambda t, tau=tau: float(  # noqa: E731
            term_curve(t, 1.0, tau=tau, estimator="modified", tau0=tau0)[0]
            / term_curve(t, 1.0, tau=tau, estimator="overlapping", tau0=tau0)[0]
        )
        assert ratio("noise_density") == pytest.approx(rn, abs=5e-5)
        assert ratio("bias_random_walk") == pytest.approx(rk, abs=5e-5)
        assert ratio("quantization") == pytest.approx(1.0 / m, rel=1e-12)
        assert ratio("rate_ramp") == 1.0
    b = term_curve("bias_instability", 1.0, tau=[1.0], estimator="modified", tau0=tau0)[0]
    r_b = b / term_curve("bias_instability", 1.0, tau=[1.0], estimator="overlapping", tau0=tau0)[0]
    # the finite-m flicker ratio at m = 100, 2.5e-5 above its m -> infinity limit 0.67462
    assert r_b == pytest.approx(0.674645, abs=1e-6) and r_b - 0.67462 == pytest.approx(
        2.5e-5, abs=2e-6
    )
    with pytest.raises(InputError, match="estimator"):
        term_curve("noise_density", 1.0, tau=[1.0], estimator="hadamard", tau0=tau0)


# -------------------------------------------------------------------- mapping coefficients -> model


def test_gm_from_bias_instability_rules():
    # docs/theory.md §6.4: ADEV: Tc = tau_min/1.893, sigma = 1.076 B;
    # MDEV: Tc = tau_min/1.565, sigma = 1.070 B.
    g = gm_from_bias_instability(3e-5, 100.0, estimator="overlapping")
    assert g.tc == pytest.approx(100.0 / 1.8926, rel=1e-4) and g.sigma == pytest.approx(
        1.0760 * 3e-5, rel=2e-4
    )
    g = gm_from_bias_instability(3e-5, 100.0, estimator="modified")
    assert g.tc == pytest.approx(100.0 / 1.5647, rel=1e-4) and g.sigma == pytest.approx(
        1.0700 * 3e-5, rel=2e-4
    )
    # Its ADEV peak equals the flicker floor 0.6643 B at tau_min, by construction.
    g = gm_from_bias_instability(3e-5, 100.0, estimator="overlapping")
    assert math.sqrt(
        gm_curve(g.sigma, g.tc, estimator="overlapping", tau0=0.01, tau=[100.0])[0]
    ) == pytest.approx(0.66428 * 3e-5, rel=1e-4)


def test_tau_of_minimum_fitted_or_recorded():
    # A recorded minimum far from the fitted curve's (a flat floor read at low EDF) is replaced by
    # the fitted one; a datasheet's figure is kept; without K the recorded value is all there is.
    fit = build_model(coeffs(gyro_axis(tmin=1000.0))).axis("gyro_x").flicker
    assert fit.tau_of_minimum_source == "fitted curve" and fit.tau_of_minimum == pytest.approx(
        173.2, rel=4e-3
    )
    c = NoiseCoefficients(
        sample_rate_hz=100.0,
        estimator="overlapping",
        axes={"gyro_x": gyro_axis(tmin=1000.0)},
        method="datasheet",
    )
    ds = build_model(c).axis("gyro_x")
    assert ds.flicker.tau_of_minimum == 1000.0 and ds.flicker.tau_of_minimum_source == "recorded"
    assert ds.gauss_markov[0].tc == pytest.approx(1000.0 / 1.8926, rel=1e-4)
    # (gm_count=1: auto would reject this rule, x1.25 off at 127 s, and fit 2 states instead)
    rec = build_model(coeffs(gyro_axis(tmin=1000.0, k=None)), gm_count=1).axis("gyro_x").flicker
    assert rec.tau_of_minimum == 1000.0 and rec.tau_of_minimum_source == "recorded"


def test_build_model_maps_each_term():
    tau0 = 0.01
    c = coeffs(
        gyro_axis("gyro_x", q=1e-5, r=1e-7),
        gyro_axis("gyro_y", b=None, gms=[(5e-5, 30.0)]),
        AxisCoefficients(axis="accel_z", noise_density=est("accel_z", "noise_density", 1e-3)),
    )
    m = build_model(c)
    assert m.dt == tau0 and set(m.triads) == {"gyro", "accel"}
    x = m.axis("gyro_x")
    # Quantization as white noise with the per-sample variance of the white-angle term:
    # N_Q^2 = 2 Q^2/tau0.
    assert x.quantization_density == pytest.approx(1e-5 * math.sqrt(2 / tau0), rel=1e-15)
    assert x.noise_density == pytest.approx(math.hypot(2e-4, x.quantization_density), rel=1e-15)
    assert x.bias_random_walk == 2e-6
    assert len(x.gauss_markov) == 1 and x.gauss_markov[0].origin == "bias_instability"
    # tau_min from the fitted curve (Q, N, B, K and R of this axis): the curve rises on both sides
    # of it (grid spacing 0.3 %); the ramp pulls it below sqrt(3) N/K = 173 s.
    assert x.flicker.method == "rule" and x.flicker.tau_of_minimum_source == "fitted curve"
    tm = x.flicker.tau_of_minimum
    fitted = lambda t: sum(  # noqa: E731
        term_curve(k, v, tau=[t], estimator="overlapping", tau0=tau0)[0]
        for k, v in (
            ("quantization", 1e-5),
            ("noise_density", 2e-4),
            ("bias_instability", 3e-5),
            ("bias_random_walk", 2e-6),
            ("rate_ramp", 1e-7),
        )
    )
    assert fitted(tm) < fitted(tm * 1.01) and fitted(tm) < fitted(tm / 1.01) and tm < 173.2
    # The rate ramp stays deterministic: recorded, no state, and the model says so.
    assert x.rate_ramp == 1e-7 and not any("ramp" in s for s in m.state_names())
    assert any("rate ramp" in n and "NOT modelled" in n for n in m.notes)
    # An identified GM is used as identified.
    y = m.axis("gyro_y")
    assert [(g.sigma, g.tc, g.origin) for g in y.gauss_markov] == [(5e-5, 30.0, "identified")]
    assert y.flicker is None
    z = m.axis("accel_z")
    assert z.state_names() == ("accel_z_velocity",) and z.bias_random_walk is None
    # Names and order in the triad: integrated errors, RW biases, GM biases.
    assert m.triad("gyro").state_names() == (
        "gyro_x_angle",
        "gyro_y_angle",
        "gyro_x_bias_rw",
        "gyro_y_bias_rw",
        "gyro_x_bias_gm1",
        "gyro_y_bias_gm1",
    )
    # Provenance gets the estimator and the fit tau ranges.
    assert m.provenance["analysis"]["estimator"] == "overlapping"
    assert m.provenance["analysis"]["fit_tau_ranges_s"]["gyro_x"]["noise_density"] == [0.02, 10.0]


def test_quantization_density_matches_per_sample_variance(rng):
    # The white-angle generator y_k = (e_{k+1} - e_k)/tau0 has per-sample variance 2 Q^2/tau0^2;
    # N_Q^2/tau0 must equal it.  n = 400000 MA(1) samples: sd of the variance estimate is
    # sqrt(2 (1 + 2 rho^2)/n) = sqrt(3/n) = 0.27 % (rho = -1/2); tolerance 1.5 % (5.5 sd).
    from imu_model.sim.generators import white_angle_noise

    q, tau0 = 3e-5, 0.005
    y = white_angle_noise(q, 400_000, tau0, rng=rng)
    m = build_model(coeffs(gyro_axis(n=None, b=None, k=None, q=q), rate=1 / tau0))
    assert m.axis("gyro_x").noise_density ** 2 / tau0 == pytest.approx(np.var(y), rel=0.015)


def test_gm_count_fit_reproduces_the_floor():
    # More GM states match the fitted N+B+K curve better over the measured range; the
    # reported worst ratios are what an independent evaluation on a finer grid gives.
    c = coeffs(gyro_axis())
    ratios = []
    for count in (1, 2, 3):
        a = build_model(c, gm_count=count).axis("gyro_x")
        f = a.flicker
        assert f.count == count == len(a.gauss_markov)
        assert f.tau_range == (0.02, 3000.0) and f.flicker_tau_range == (20.0, 400.0)
        tau = np.geomspace(*f.tau_range, 2000)
        base = term_curve(
            "noise_density", 2e-4, tau=tau, estimator="overlapping", tau0=0.01
        ) + term_curve("bias_random_walk", 2e-6, tau=tau, estimator="overlapping", tau0=0.01)
        model = base + sum(
            gm_curve(g.sigma, g.tc, estimator="overlapping", tau0=0.01, tau=tau)
            for g in a.gauss_markov
        )
        fitted = base + term_curve(
            "bias_instability", 3e-5, tau=tau, estimator="overlapping", tau0=0.01
        )
        r = np.sqrt(model / fitted)
        worst = float(np.max(np.maximum(r, 1 / r)))
        assert worst == pytest.approx(f.worst_ratio_total, rel=2e-3)
        ratios.append(f.worst_ratio_total)
        assert all(g.tc >= DT_TC_RATIO * 0.01 for g in a.gauss_markov)
    assert ratios[0] > ratios[1] > ratios[2]
    assert (
        ratios[2] < 1.02
    )  # three GMs a decade apart emulate the floor within 2 % (docs/theory.md §6.4)


@pytest.mark.slow  # a few seconds: the full tier (pytest --full)
def test_fit_flicker_gm_alone():
    # Without N and K, three GMs have to carry the floor by themselves over 2 decades.
    gms, approx = fit_flicker_gm(
        1e-4, count=3, tau_range=(1.0, 100.0), estimator="modified", tau0=0.01
    )
    tau = np.geomspace(1.0, 100.0, 500)
    total = sum(gm_curve(g.sigma, g.tc, estimator="modified", tau0=0.01, tau=tau) for g in gms)
    r = np.sqrt(
        total / term_curve("bias_instability", 1e-4, tau=tau, estimator="modified", tau0=0.01)
    )
    assert np.max(np.maximum(r, 1 / r)) == pytest.approx(approx.worst_ratio_flicker, rel=2e-3)
    assert approx.worst_ratio_flicker < 1.1


def test_inflation_is_explicit_and_recorded():
    c = coeffs(
        gyro_axis(),
        AxisCoefficients(axis="accel_x", noise_density=est("accel_x", "noise_density", 1e-3)),
    )
    base = build_model(c)
    infl = Inflation.parse(
        "noise_density=2,gyro.bias_random_walk=3,bias_instability=1.5", reason="vibration"
    )
    m = build_model(c, inflation=infl)
    g0, g = base.axis("gyro_x"), m.axis("gyro_x")
    assert g.noise_density == 2 * g0.noise_density
    assert g.bias_random_walk == 3 * g0.bias_random_walk
    assert (
        g.gauss_markov[0].sigma == 1.5 * g0.gauss_markov[0].sigma
        and g.gauss_markov[0].tc == g0.gauss_markov[0].tc
    )
    assert g.inflation == {"noise_density": 2.0, "bias_instability": 1.5, "bias_random_walk": 3.0}
    assert m.axis("accel_x").inflation == {"noise_density": 2.0}
    assert m.inflation.reason == "vibration"
    # Coefficients stay as identified.
    assert m.coefficients.axes["gyro_x"].noise_density.value == 2e-4
    assert Inflation.parse("1.5", reason="x").factor("accel", "bias_random_walk") == 1.5
    for spec, msg in (
        ("noise_density=x", "not a number"),
        ("turbo=2", "cannot inflate"),
        ("0", "between 0.001 and 1000"),
        # a model with every white noise deflated to 0 (Rd underflows: a filter that trusts
        # each sample exactly, which validate met as an OverflowError)
        ("1e-300", "between 0.001 and 1000"),
        ("1e4", "between 0.001 and 1000"),
    ):
        with pytest.raises(InputError, match=msg):
            Inflation.parse(spec, reason="r")
    with pytest.raises(InputError, match="gives noise_density twice") as exc:
        Inflation.parse("noise_density=2,noise_density=3", reason="r")
    assert exc.value.param == "spec"
    with pytest.raises(InputError, match="not a number") as exc:
        Inflation.parse("noise_density=x", reason="r")
    assert exc.value.param == "spec"
    with pytest.raises(InputError, match="say why") as exc:
        Inflation.parse("2", reason=" ")
    assert exc.value.param == "reason"


def test_bad_coefficients():
    with pytest.raises(FitError, match="gyro_x has no usable noise term"):
        build_model(coeffs(gyro_axis(n=None, b=None, k=None)))
    with pytest.raises(FitError, match="no white-noise term"):
        build_model(coeffs(gyro_axis(n=None)))
    bare = AxisCoefficients(
        axis="gyro_x",
        noise_density=Estimate(value=2e-4, ci95=(1.9e-4, 2.1e-4), unit="rad/s/sqrt(Hz)"),
        bias_instability=Estimate(value=3e-5, ci95=(2e-5, 4e-5), unit="rad/s"),
    )
    with pytest.raises(FitError, match="tau of the curve minimum"):
        build_model(coeffs(bare))  # neither a minimum nor any tau range to fit over
    for bad in (4, 0, "many", True, 2.0, None):
        with pytest.raises(InputError, match="must be auto, 1, 2 or 3") as exc:
            build_model(coeffs(gyro_axis()), gm_count=bad)
        assert exc.value.param == "gm_count"


def test_one_gm_is_fitted_when_the_curve_has_no_minimum():
    # No K and no recorded minimum: the floor reaches the end of the data, so the one
    # GM state is fitted to it over the measured range instead of a tau_min rule.
    m = build_model(coeffs(gyro_axis(tmin=None, k=None)), gm_count=1)
    f = m.axis("gyro_x").flicker
    assert f.method == "fit" and f.count == 1 and len(m.axis("gyro_x").gauss_markov) == 1
    # one GM mimics a floor only within about +-1/2 decade of its peak (docs/theory.md §6.4): over
    # the 1.3 decades of B (20-400 s) the GM alone is within 1.8x of the floor (the tau_min
    # rule gives 1.75 there), while the total curve next to N stays within 10 %
    assert f.worst_ratio_flicker < 1.8 and f.worst_ratio_total < 1.1
    # auto takes the same fallback: the one fitted state is already within the limit.
    auto = build_model(coeffs(gyro_axis(tmin=None, k=None)))
    assert auto.axis("gyro_x").gauss_markov == m.axis("gyro_x").gauss_markov
    (note,) = auto.notes
    assert note.startswith("gyro_x: the fitted curve has no minimum inside the data")
    assert note.endswith(f"; 1 GM state fitted (worst ratio {f.worst_ratio_total:.3g})")


def _seed2026_gyro_y():
    # gyro_y as identify() finds it for the consumer-mems preset simulated 2 h at seed 2026
    # (benchmarks/validate_power.py::generated_model(2.0, 2026)): K not identified ("1.98
    # standard errors above zero (needs 2)"), so the flicker floor runs to the longest tau.
    a = "gyro_y"
    return AxisCoefficients(
        axis=a,
        noise_density=est(a, "noise_density", 7.86629765728434e-05, (0.01, 50.12)),
        bias_instability=est(a, "bias_instability", 2.7095306063542244e-05, (7.94, 1584.89)),
        tau_of_minimum=79.43,
    )


def _gm_avar_ieee(sigma, tc, tau):
    # IEEE 952 / docs/theory.md §3.1 closed form of a GM's AVAR, written out independently of
    # gm_avar.
    x = tau / tc
    return 2 * sigma**2 * tc / tau * (1 - (3 - 4 * np.exp(-x) + np.exp(-2 * x)) / (2 * x))


def _total_worst(a, n, b, tau):
    """Worst deviation ratio (either way) of the axis model (N + its GMs) to the fitted N + B
    curve."""
    model = n**2 / tau + sum(_gm_avar_ieee(g.sigma, g.tc, tau) for g in a.gauss_markov)
    fitted = n**2 / tau + 2 * math.log(2) / math.pi * b**2
    r = np.sqrt(model / fitted)
    return float(np.max(np.maximum(r, 1 / r)))


def test_auto_fits_states_where_one_gm_falls_off():
    n, b = 7.86629765728434e-05, 2.7095306063542244e-05
    c = coeffs(_seed2026_gyro_y())
    one = build_model(c, gm_count=1).axis("gyro_y")
    # The rule: Tc = 79.43/1.8926 = 41.97 s.  At the longest tau, 1585 s = 38 Tc, the GM's ADEV
    # has fallen like 1/sqrt(tau) while the flicker floor stays at 0.6643 B: the model is 2.64x
    # below the fitted curve there (evaluated independently of the module's ratio grid).
    g = one.gauss_markov[0]
    assert one.flicker.method == "rule" and g.tc == pytest.approx(79.43 / 1.8926, rel=1e-4)
    end = np.array([1584.89])
    assert one.flicker.worst_ratio_total == pytest.approx(_total_worst(one, n, b, end), rel=1e-9)
    assert one.flicker.worst_ratio_total == pytest.approx(2.64, abs=0.01)
    m = build_model(c)
    a = m.axis("gyro_y")
    assert m.gm_count == "auto" and m.gm_counts == {"gyro_y": 2}
    # 2 states meet the limit, so auto stops there: exactly the gm_count=2 fit, and on a grid
    # 15x finer than the module's the model stays within the limit of the fitted curve.
    two = build_model(c, gm_count=2).axis("gyro_y")
    assert (
        a.gauss_markov == two.gauss_markov
        and dataclasses.replace(a.flicker, selection=None) == two.flicker
    )
    worst = _total_worst(a, n, b, np.geomspace(0.01, 1584.89, 3000))
    assert (
        worst == pytest.approx(a.flicker.worst_ratio_total, rel=2e-3)
        and worst < GM_AUTO_WORST_RATIO
    )
    assert a.flicker.worst_ratio_total == pytest.approx(1.069, abs=0.005)
    assert all(g.tc >= DT_TC_RATIO * 0.01 for g in a.gauss_markov)
    (note,) = m.notes
    assert (
        note.startswith("gyro_y: 1 GM state by") and "would be off by x2.64 at tau = 1585 s" in note
    )
    assert note.endswith("; 2 GM states fitted (worst ratio 1.07)")
    assert a.flicker.selection == "auto: " + note.removeprefix("gyro_y: ")


def test_auto_keeps_the_rule_where_the_floor_is_bounded():
    # N and K bound the floor: N^2/tau and K^2 tau/3 equal the floor 0.4413 B^2 at 101 s and 298 s
    # (gyro_x) and at 25 s and 1190 s (gyro_z, 1.7 decades), both about the minimum sqrt(3) N/K =
    # 173 s.  The rule's worst ratios over 0.02-3000 s are 1.07 and 1.21, within the limit, so auto
    # is the gm_count=1 model.
    c = coeffs(gyro_axis(), gyro_axis("gyro_z", n=1e-4, b=3e-5, k=1e-6))
    auto, rule = build_model(c), build_model(c, gm_count=1)
    for axis in ("gyro_x", "gyro_z"):
        a, r = auto.axis(axis), rule.axis(axis)
        assert r.flicker.worst_ratio_total < GM_AUTO_WORST_RATIO
        assert a.gauss_markov == r.gauss_markov and a.noise_density == r.noise_density
        assert dataclasses.replace(a.flicker, selection=None) == r.flicker
        assert a.flicker.selection.startswith("auto: 1 GM state by")
        assert a.flicker.selection.endswith(
            f"within x{r.flicker.worst_ratio_total:.3g} of the fitted curve over 0.02-3000 s"
            " (limit 1.25)"
        )
    assert auto.axis("gyro_x").flicker.worst_ratio_total == pytest.approx(1.074, abs=0.002)
    assert auto.axis("gyro_z").flicker.worst_ratio_total == pytest.approx(1.211, abs=0.002)
    da, dr = auto.discretize(), rule.discretize()
    assert da.state_names == dr.state_names and len(da.state_names) == 6
    for name in ("Phi", "Qd", "H", "Rd"):
        assert np.array_equal(getattr(da, name), getattr(dr, name))
    assert auto.notes == () and auto.gm_count == "auto" and rule.gm_count == 1
    # Per axis: next to the bounded gyro_x, the seed-2026 gyro_y (no K) gets 2 fitted states.
    mixed = build_model(coeffs(gyro_axis(), _seed2026_gyro_y()))
    assert mixed.gm_counts == {"gyro_x": 1, "gyro_y": 2}


def test_auto_on_a_datasheet_uses_the_rule_and_says_so():
    # A datasheet gives B and the tau of its minimum, no measured range to check a model curve
    # against: auto keeps the §6.4 rule (the same states as gm_count=1) and writes one note.
    fig = DatasheetFigures(sensor="gyro", noise_density=2e-4, bias_instability=3e-5, bias_tau=100.0)
    c = datasheet_coefficients([fig], sample_rate_hz=100.0)
    auto, rule = build_model(c), build_model(c, gm_count=1)
    for a in auto.axes:
        assert a.gauss_markov == rule.axis(a.axis).gauss_markov and a.flicker.method == "rule"
        assert a.gauss_markov[0].tc == pytest.approx(100.0 / 1.8926, rel=1e-4)
        assert a.flicker.selection.startswith("auto: 1 GM state by")
        assert "unchecked" in a.flicker.selection
    assert len(auto.notes) == 1 and auto.notes[0].startswith(
        "gyro_x, gyro_y, gyro_z: 1 GM state each by the"
    )
    assert "unchecked" in auto.notes[0] and rule.notes == ()


def test_dt_limits():
    # The rule (gm_count=1) with a recorded tau_min: Tc = 10/1.8926 = 5.28 s -> dt <= 1.057 s.
    c = coeffs(gyro_axis(tmin=10.0, k=None))
    tc = build_model(c, gm_count=1).axis("gyro_x").gauss_markov[0].tc
    assert build_model(c, gm_count=1, dt=tc / DT_TC_RATIO).dt == tc / DT_TC_RATIO
    with pytest.raises(
        InputError, match=r"too large for the Gauss-Markov state gyro_x_bias_gm1 \(Tc = 5.284 s\)"
    ):
        build_model(c, gm_count=1, dt=1.2)
    with pytest.raises(InputError, match="shorter than the sample period") as exc:
        build_model(c, dt=0.001)
    assert exc.value.param == "dt"
    m = build_model(c, gm_count=1)
    with pytest.raises(InputError, match="too large"):
        m.discretize(2.0)


def test_auto_respects_the_filter_step():
    # N, B, K bounded (rule within 1.07): at dt = 20 s the rule's Tc = 91.5 s (fitted tau_min 173 s
    # / 1.8926) breaks Tc >= 5 dt = 100 s; explicit gm_count=1 refuses, auto fits states with
    # Tc >= 100 s instead and says why.
    c = coeffs(gyro_axis())
    rule = build_model(c, gm_count=1).axis("gyro_x").gauss_markov[0]
    assert rule.tc == pytest.approx(173.2 / 1.8926, rel=4e-3) and rule.tc < 100.0
    with pytest.raises(InputError, match="too large for the Gauss-Markov state"):
        build_model(c, gm_count=1, dt=20.0)
    m = build_model(c, dt=20.0)
    a = m.axis("gyro_x")
    assert a.flicker.method == "fit" and all(g.tc >= 100.0 for g in a.gauss_markov)
    assert a.flicker.worst_ratio_total <= GM_AUTO_WORST_RATIO
    assert any(
        n.startswith("gyro_x: 1 GM state by")
        and "would have Tc = 91." in n
        and "below 5 dt = 100 s" in n
        for n in m.notes
    )


# ----------------------------------------------------------------------- discrete model vs its AVAR


def _simulate_angles(dm, n_steps, rng):
    """Run x[k+1] = Phi x[k] + w[k], w ~ N(0, Qd), for the model's structure; return the
    integrated-error states.

    The bias block of Phi must be diagonal (RW: 1, GM: phi) and the integrated errors must not feed
    the biases; then every bias state is a first-order recursion and every integrated error a
    cumulative sum of (Phi row . biases + w), which runs in numpy at full length.
    """
    import scipy.signal

    names = dm.state_names
    integ = [i for i, s in enumerate(names) if s.endswith(("_angle", "_velocity"))]
    bias = [i for i in range(len(names)) if i not in integ]
    P = dm.Phi
    assert np.array_equal(P[np.ix_(integ, integ)], np.eye(len(integ)))
    assert not np.any(P[np.ix_(bias, integ)])
    pb = P[np.ix_(bias, bias)]
    assert np.array_equal(pb, np.diag(np.diag(pb)))
    L = np.linalg.cholesky(dm.Qd)
    w = rng.standard_normal((n_steps, len(names))) @ L.T
    x = np.empty_like(w)
    for j in bias:
        phi = P[j, j]
        x0 = 0.0
        if phi < 1.0:  # GM: start stationary, var = q / (1 - phi^2)
            x0 = math.sqrt(dm.Qd[j, j] / (1 - phi * phi)) * rng.standard_normal()
        # lfilter gives y[k] = phi y[k-1] + w[k] = b[k+1] (y[-1] = b[0] = x0); the state at
        # step k is b[k].
        y, _ = scipy.signal.lfilter([1.0], [1.0, -phi], w[:, j], zi=[phi * x0])
        x[:, j] = np.concatenate([[x0], y[:-1]])
    for i in integ:
        drive = x[:, bias] @ P[i, bias] + w[:, i]
        x[:, i] = np.concatenate([[0.0], np.cumsum(drive[:-1])])
    return {names[i]: x[:, i] for i in integ}


@pytest.mark.slow
def test_discrete_model_reproduces_its_continuous_avar(rng):
    # The exact discretization makes the sampled integrated error x(k dt) equal in law to the
    # continuous process, so the Allan variance of those samples (phase data) has expectation
    # equal to the continuous AVAR of every term at every tau (docs/theory.md §3.1), and the MVAR
    # too (exact finite-m for N and K, continuous limit for GM: < 1e-5 off at m >= 100).
    #
    # One term per axis (white, RW, GM), each on a gyro and an accel axis (2 replicates),
    # 2^20 steps.  Tolerance: Greenhall-Riley (docs/theory.md §4.2) OAVAR 1/EDF ~ a0 m/(M-2m) with
    # a0 <= 1.079 for every noise from white to random-walk FM (a GM lies between them), MVAR
    # EDF >= 0.77 (M-3m)/m (RW, the worst); the estimate's relative sd is sqrt(2/EDF), and
    # 4.5 sd over the 22 comparisons keeps the chance of a false failure below 1e-4.
    from imu_model.allan.estimators import allan_variances

    dt, M = 0.01, 2**20
    tiny = 1e-9  # AxisModel needs N > 0; N^2/tau is 1e-10 of the RW/GM terms here
    spec = {
        "x": {"noise_density": 1e-3},
        "y": {"noise_density": tiny, "bias_random_walk": 1e-3},
        "z": {"noise_density": tiny, "gauss_markov": (GaussMarkovState(sigma=1e-2, tc=1.0),)},
    }
    triads = [
        TriadModel(sensor=s, axes=tuple(AxisModel(axis=f"{s}_{a}", **kw) for a, kw in spec.items()))
        for s in ("gyro", "accel")
    ]
    angles = {}
    for t in triads:
        angles.update(_simulate_angles(t.discretize(dt), M, rng))
    checks = {"x": (1, 10, 100, 1000), "y": (1, 10, 100, 1000), "z": (10, 100, 300)}
    for a, ms in checks.items():
        axis_model = triads[0].axis(f"gyro_{a}")
        # The rate the filter sees over each step is the increment of the integrated error / dt;
        # the Allan engine integrates it back to the same phase.
        rates = [np.diff(angles[n]) / dt for n in (f"gyro_{a}_angle", f"accel_{a}_velocity")]
        for estimator, a0, min_m in (
            ("overlapping", 1.079, 1),
            ("modified", 1 / 0.77, 100 if a == "z" else 1),
        ):
            ms_used = np.array([m for m in ms if m >= min_m])
            per_axis = [
                allan_variances(y, ms_used, tau0=dt, estimators=(estimator,))[estimator][0]
                for y in rates
            ]
            got_all = np.mean(per_axis, axis=0)
            theory = axis_model.avar(ms_used * dt, estimator=estimator, tau0=dt)
            for m, got, want in zip(ms_used, got_all, theory, strict=True):
                edf = 2 * (M - 3 * m) / (a0 * m)
                tol = 4.5 * math.sqrt(2 / edf)
                assert abs(got / want - 1) < tol, (a, estimator, m, got / want, tol)


# ----------------------------------------------------------------------------- interop


def test_to_control_named_and_consistent():
    import control

    m = build_model(coeffs(gyro_axis(), gyro_axis("gyro_y", b=None)))
    sys_c = m.to_control()
    cm = m.continuous()
    assert sys_c.state_labels == list(cm.state_names)
    assert sys_c.input_labels[:2] == ["gyro_x_white", "gyro_y_white"]
    assert sys_c.output_labels == ["gyro_x", "gyro_y"]
    assert np.array_equal(sys_c.A, cm.F) and np.array_equal(sys_c.D, cm.D)
    # python-control's own zero-order-hold discretization gives the same Phi.
    zoh = control.sample_system(sys_c, 0.01, method="zoh")
    d = m.discretize(0.01)
    assert np.allclose(zoh.A, d.Phi, rtol=1e-12, atol=1e-15)
    sys_d = m.to_control(0.01)
    n = len(d.state_names)
    B = sys_d.B[:, :n]
    assert sys_d.dt == 0.01 and sys_d.state_labels == list(d.state_names)
    assert np.allclose(B @ B.T, d.Qd, rtol=1e-10, atol=1e-30)
    assert np.allclose(sys_d.D[:, n:] ** 2, d.Rd, rtol=1e-12)


def test_filterpy_filter_configured():
    m = build_model(coeffs(gyro_axis()))
    kf = m.kalman_filter()
    d = m.discretize()
    assert np.array_equal(kf.F, d.Phi) and np.array_equal(kf.Q, d.Qd)
    assert np.array_equal(kf.H, d.H) and np.array_equal(kf.R, d.Rd)
    assert kf.state_names == d.state_names
    gm = d.index("gyro_x_bias_gm1")
    assert kf.P[gm, gm] == m.axis("gyro_x").gauss_markov[0].sigma ** 2
    assert kf.P[d.index("gyro_x_bias_rw"), d.index("gyro_x_bias_rw")] == 0.0
    kf.predict()
    kf.update(np.array([[1e-4]]))
    assert kf.x.shape == (3, 1) and np.all(np.isfinite(kf.P))
    with pytest.raises(InputError, match="P0 must have shape"):
        m.kalman_filter(P0=np.eye(2))


# ------------------------------------------------------------ datasheet units (docs/theory.md §6.7)


@pytest.mark.parametrize(
    "text, quantity, sensor, si",
    [
        ("1 deg/sqrt(h)", "noise_density", "gyro", 2.9089e-4),
        ("0.016666666666666666 deg/s/sqrt(Hz)", "noise_density", "gyro", 2.9089e-4),
        ("60 deg/h/sqrt(Hz)", "noise_density", "gyro", 2.9089e-4),
        ("1 deg/h", "bias_instability", "gyro", 4.8481e-6),
        ("2.7778e-4 deg/s", "bias_instability", "gyro", 4.8481e-6),
        ("1 deg/h/sqrt(h)", "bias_random_walk", "gyro", 8.0802e-8),
        ("1 deg/h^2", "rate_ramp", "gyro", 1.3467e-9),
        ("1 m/s/sqrt(h)", "noise_density", "accel", 1 / 60),
        ("1699.5 ug/sqrt(Hz)", "noise_density", "accel", 1 / 60),
        ("1 ug", "bias_instability", "accel", 9.80665e-6),
        ("1 m/s/h/sqrt(h)", "bias_random_walk", "accel", 1 / 216000),
        ("2 min", "tau", "gyro", 120.0),
    ],
)
def test_unit_conversions_both_directions(text, quantity, sensor, si):
    # docs/theory.md §6.7, customary -> SI by the datasheet parser, SI -> customary by
    # imu_model.units.
    value = parse_quantity(text, quantity=quantity, sensor=sensor)
    assert value == pytest.approx(si, rel=5e-5)
    if quantity != "tau":
        number = float(text.split()[0])
        unit = text.split()[1]
        label, factor = customary(
            f"{sensor}_x", quantity if quantity != "resolution" else "bias_instability"
        )
        if label == unit:
            assert value * factor == pytest.approx(number, rel=1e-12)
    assert (
        pytest.approx(2.9089e-4, rel=2e-5) == DEG_PER_SQRT_H
        and pytest.approx(4.8481e-6, rel=2e-5) == DEG_PER_H
    )
    assert (
        pytest.approx(8.0802e-8, rel=2e-5) == DEG_PER_H_PER_SQRT_H
        and pytest.approx(1.3467e-9, rel=4e-5) == DEG_PER_H2
    )
    assert pytest.approx(9.80665e-6, rel=1e-15) == UG


@pytest.mark.parametrize(
    "text, msg",
    [
        ("0.2", "has no unit"),
        ("0.2 deg/h", "needs angle time\\^-1/2"),
        ("deg/h", "does not start with a number"),
        ("0.2 furlong/sqrt(h)", "unknown unit 'furlong'"),
        ("0.2 deg/sqrt(h", "ends too early"),
        ("-1 deg/sqrt(h)", "positive"),
    ],
)
def test_datasheet_bad_values(text, msg):
    with pytest.raises(InputError, match=msg):
        parse_quantity(text, quantity="noise_density", sensor="gyro", option="--gyro-arw")


def test_datasheet_coefficients_one_sided_and_resolution():
    # docs/theory.md §7.2: a one-sided ND gives N = ND/sqrt(2); the ADIS16448 example:
    # 0.0135 deg/s/sqrt(Hz) one-sided is 0.57 deg/sqrt(h).  §7.4: resolution adds
    # LSB^2 tau0/12 to N^2.
    nd = parse_quantity("0.0135 deg/s/sqrt(Hz)", quantity="noise_density")
    n = density_to_two_sided(nd, "one-sided")
    assert n / DEG_PER_SQRT_H == pytest.approx(0.5728, abs=1e-4)
    assert density_to_two_sided(nd, "two-sided") == nd
    lsb = parse_quantity("0.05 deg/s", quantity="resolution")
    c = datasheet_coefficients(
        [
            DatasheetFigures(
                sensor="gyro",
                noise_density=n,
                resolution=lsb,
                bias_instability=1e-5,
                bias_tau=100.0,
            )
        ],
        sample_rate_hz=100.0,
    )
    assert set(c.axes) == {"gyro_x", "gyro_y", "gyro_z"}
    assert c.axes["gyro_y"].noise_density.value == pytest.approx(
        math.sqrt(n**2 + lsb**2 * 0.01 / 12), rel=1e-15
    )
    assert c.axes["gyro_z"].tau_of_minimum == 100.0 and c.info["source"] == "datasheet"
    with pytest.raises(InputError, match="bias_tau of the gyro figures"):
        fig = DatasheetFigures(sensor="gyro", noise_density=n, bias_instability=1e-5)
        datasheet_coefficients([fig], sample_rate_hz=100)


def test_datasheet_coefficients_representable_range():
    # Each figure's variances must stay within 1e-150..1e50 (SI): N^2/tau0 at 100 Hz gives
    # N <= sqrt(1e50/100) = 1e24; at dt = 1e4 s, Q_angle = K^2 dt^3/3 gives
    # K <= sqrt(3e50/1e12) = 1.73e19.  The error names <sensor>_<field>.
    fig = DatasheetFigures(sensor="gyro", noise_density=1e24)
    assert datasheet_coefficients([fig], sample_rate_hz=100.0).axes["gyro_x"].noise_density
    with pytest.raises(InputError, match=r"and 1e\+24 rad/s/sqrt\(Hz\)") as exc:
        datasheet_coefficients(
            [DatasheetFigures(sensor="gyro", noise_density=1.01e24)], sample_rate_hz=100.0
        )
    assert exc.value.param == "gyro_noise_density"
    rw = DatasheetFigures(sensor="accel", noise_density=1e-3, bias_random_walk=2e19)
    with pytest.raises(InputError, match=r"and 1.73e\+19") as exc:
        datasheet_coefficients([rw], sample_rate_hz=100.0, dt=1e4)
    assert exc.value.param == "accel_bias_random_walk"
    # the readers' rate limits (a model written is one read back)
    for rate in (1e-4, 2e7):
        with pytest.raises(InputError, match="between 0.001 and 1e\\+07 Hz") as exc:
            datasheet_coefficients([fig], sample_rate_hz=rate)
        assert exc.value.param == "sample_rate_hz"
    with pytest.raises(InputError, match="at most 1e\\+07 s") as exc:
        datasheet_coefficients([fig], sample_rate_hz=1.0, dt=2e7)
    assert exc.value.param == "dt"


def test_a_random_walk_just_short_of_significance_is_named_in_the_notes():
    # the model has no RW state then; a filter would believe the bias bounded, so the user is told.
    # The model reads the typed significance the fit recorded, not the sentence beside it.
    def coefficients(z):
        def est(t, v, tr):
            return Estimate(
                value=v, ci95=(0.9 * v, 1.1 * v), unit=term_unit("gyro_y", t), tau_range=tr
            )

        axis = AxisCoefficients(
            axis="gyro_y",
            noise_density=est("noise_density", 7.9e-5, (0.01, 50.0)),
            bias_instability=est("bias_instability", 2.7e-5, (8.0, 1585.0)),
            tau_of_minimum=79.4,
            null_reasons={"bias_random_walk": "not supported by the data"},
            significance={"bias_random_walk": z},
        )
        return NoiseCoefficients(
            sample_rate_hz=100.0, estimator="overlapping", axes={"gyro_y": axis}
        )

    notes = build_model(coefficients(1.98)).notes
    hit = [n for n in notes if n.startswith("no random-walk state on gyro_y (1.98 standard errors")]
    assert len(hit) == 1 and "imu-model validate" in hit[0]
    zero = 0.0
    assert not any("no random-walk state" in n for n in build_model(coefficients(zero)).notes)
