"""The attitude filter: its matrices, filterpy against the compiled Monte Carlo loop, and
consistency."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from imu_model.ahrs.consistency import MIN_EVALUATIONS, _run_kernel, consistency_monte_carlo
from imu_model.ahrs.filter import (
    DEFAULT_ATTITUDE_SIGMA,
    AhrsNoise,
    AttitudeFilter,
    TruthProfile,
    _compose_axis,
    heading_of,
    initial_covariance,
    quat_from_euler,
    quat_from_rotvec,
    quat_multiply,
    quat_to_dcm,
    step_model,
)
from imu_model.ahrs.rotations import rotvec_between
from imu_model.exceptions import InputError
from imu_model.sim.discrete import AxisNoise, DiscreteAxisModel
from imu_model.units import DEG, DEG_PER_H, DEG_PER_H_PER_SQRT_H, DEG_PER_SQRT_H, G0, UG


def _gyro(arw, bi, rrw, tc=100.0):
    # B as one GM state by theory.md §6.4 (sigma = 1.076 B), plus a random walk
    return AxisNoise(
        noise_density=arw * DEG_PER_SQRT_H,
        bias_random_walk=rrw * DEG_PER_H_PER_SQRT_H,
        gauss_markov=((1.076 * bi * DEG_PER_H, tc),),
    )


#: the consumer-mems preset's gyro numbers (imu_model.sim.presets), B as one GM
NOISE = AhrsNoise(
    gyro=(_gyro(0.25, 4, 15), _gyro(0.27, 5, 12), _gyro(0.30, 6, 20)),
    accel_noise_density=(120 * UG, 130 * UG, 160 * UG),
    heading_noise=0.5 * DEG,
)


# ------------------------------------------------------------------ quaternions


def test_quaternion_round_trips(rng):
    v = rng.standard_normal((50, 3)) * 0.7
    q = quat_from_rotvec(v)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(rotvec_between(q, np.tile([1.0, 0, 0, 0], (50, 1))), v, atol=1e-13)
    C = quat_to_dcm(q)
    np.testing.assert_allclose(
        C @ np.swapaxes(C, -1, -2), np.broadcast_to(np.eye(3), C.shape), atol=1e-14
    )
    # a rotation about z by psi has heading psi
    assert heading_of(quat_to_dcm(quat_from_rotvec(np.array([0, 0, 0.4])))) == pytest.approx(
        0.4, abs=1e-15
    )
    # z-y-x Euler: yaw 30 deg, pitch 0, roll 0 is the same rotation
    np.testing.assert_allclose(
        quat_from_euler(0, 0, 30 * DEG), quat_from_rotvec(np.array([0, 0, 30 * DEG]))
    )
    # Rodrigues: C(exp(v)) x = x cos a + (u x x) sin a + u (u.x)(1 - cos a)
    a, u, x = 0.9, np.array([0.0, 0.6, 0.8]), np.array([1.0, 2.0, -1.0])
    rod = x * math.cos(a) + np.cross(u, x) * math.sin(a) + u * (u @ x) * (1 - math.cos(a))
    np.testing.assert_allclose(quat_to_dcm(quat_from_rotvec(a * u)) @ x, rod, atol=1e-15)
    # left multiplication by exp(dtheta) is recovered by rotvec_between
    qe = quat_from_euler(0.1, -0.2, 1.0)
    d = np.array([1e-3, -2e-3, 3e-3])
    np.testing.assert_allclose(
        rotvec_between(quat_multiply(quat_from_rotvec(d), qe), qe), d, atol=1e-15
    )


# ------------------------------------------------------------------ the filter's matrices


def test_step_composition_is_exact_for_the_discrete_model():
    # Over K samples of the discrete model: angle white variance K dt^2 (N^2/dt) = N^2 K dt;
    # GM: Phi_angle = dt (1 - phi^K)/(1 - phi), Phi = phi^K, Q = sigma^2 (1 - phi^2K);
    # RW: Phi_angle = K dt, Q = K q, Q_angle,rw = q dt K(K-1)/2
    # (sum over the K steps of the drive's reach)
    n, k, s, tc, dt, K = 2e-3, 3e-5, 4e-4, 50.0, 0.01, 10
    m = DiscreteAxisModel.from_noise(
        AxisNoise(noise_density=n, bias_random_walk=k, gauss_markov=((s, tc),)), dt
    )
    Phi, Q = _compose_axis(m, K)
    phi = math.exp(-dt / tc)
    q_rw = k**2 * dt
    assert Phi[0, 1] == pytest.approx(K * dt, rel=1e-14)
    assert Phi[0, 2] == pytest.approx(dt * (1 - phi**K) / (1 - phi), rel=1e-12)
    assert Phi[2, 2] == pytest.approx(phi**K, rel=1e-14)
    assert Q[1, 1] == pytest.approx(K * q_rw, rel=1e-13)
    assert Q[2, 2] == pytest.approx(s**2 * (1 - phi ** (2 * K)), rel=1e-12)
    assert Q[0, 1] == pytest.approx(q_rw * dt * K * (K - 1) / 2, rel=1e-12)
    assert Q[1, 2] == 0.0
    # angle = dt sum_{k<K} x_k, x_k = sum_{i<k} phi^(k-1-i) w_i: drive i reaches the angle with
    # weight dt (1 - phi^(K-1-i)) / (1 - phi) (K-1-i for the random walk), plus white N^2 K dt
    j = np.arange(K)
    q_gm = s**2 * (1 - phi**2)
    expected = n**2 * K * dt + dt**2 * (
        q_rw * np.sum(j**2) + q_gm * np.sum(((1 - phi**j) / (1 - phi)) ** 2)
    )
    assert Q[0, 0] == pytest.approx(expected, rel=1e-12)


def test_attitude_filter_rejects_bad_input():
    with pytest.raises(InputError, match="three AxisNoise"):
        AhrsNoise(gyro=(NOISE.gyro[0],), accel_noise_density=(1e-3,) * 3)
    with pytest.raises(InputError, match="accel_noise_density"):
        AhrsNoise(gyro=NOISE.gyro, accel_noise_density=(1e-3, 0.0, 1e-3))
    with pytest.raises(InputError, match="white noise density"):
        AhrsNoise(gyro=(AxisNoise(noise_density=0.0),) * 3, accel_noise_density=(1e-3,) * 3)
    with pytest.raises(InputError, match="profile kind"):
        TruthProfile(kind="spin")
    with pytest.raises(InputError, match="q0"):
        AttitudeFilter(NOISE, sample_rate_hz=100.0, q0=[0, 0, 0, 0])
    f = AttitudeFilter(NOISE, sample_rate_hz=100.0, update_every=5, q0=[1, 0, 0, 0])
    with pytest.raises(InputError, match=r"shape \(5, 3\)"):
        f.step(np.zeros((10, 3)))
    with pytest.raises(InputError, match="heading_noise"):
        consistency_monte_carlo(
            AhrsNoise(gyro=NOISE.gyro, accel_noise_density=NOISE.accel_noise_density),
            duration_s=10,
            runs=2,
            use_heading=True,
        )


def test_compiled_loop_equals_the_filterpy_filter(rng):
    # Same inputs through AttitudeFilter (filterpy KalmanFilter, Joseph update) and through the
    # compiled Monte Carlo loop (P - K S K^T, structured predict): equal to rounding.
    K, steps, dt = 10, 300, 0.01
    prof = TruthProfile.rotation(rate=5 * DEG, axis=(0.2, 0.1, 1.0))
    q_true = prof.attitude(np.arange(steps + 1) * K * dt)
    gyro = prof.body_rate + rng.standard_normal((steps, K, 3)) * 1e-3 + 2e-4
    C = quat_to_dcm(q_true)
    acc = (
        np.einsum("kji,j->ki", C[1:], np.array([0.0, 0.0, G0]))
        + rng.standard_normal((steps, 3)) * 0.01
    )
    head = heading_of(C[1:]) + rng.standard_normal(steps) * 0.01
    q0 = quat_multiply(quat_from_rotvec(np.array([0.01, -0.02, 0.03])), q_true[0])
    f = AttitudeFilter(NOISE, sample_rate_hz=1 / dt, update_every=K, q0=q0)
    for k in range(steps):
        f.step(gyro[k], acc[k], head[k])
    sm = step_model(NOISE, dt, K)
    P0 = initial_covariance(sm, DEFAULT_ATTITUDE_SIGMA)
    _, _, _, _, q_out, P_out = _run_kernel(
        sm,
        NOISE,
        dt,
        (gyro.sum(axis=1) * dt)[None],
        acc[None],
        head[None],
        True,
        q0[None],
        P0,
        q_true,
        np.zeros((1, steps + 1, sm.n_bias)),
        np.array([steps]),
    )
    np.testing.assert_allclose(q_out[0], f.q, atol=1e-13)
    np.testing.assert_allclose(P_out[0], f.P, rtol=0, atol=1e-12 * np.abs(f.P).max())


# ------------------------------------------------------------------ consistency


@pytest.mark.parametrize(
    "profile", [TruthProfile.static(), TruthProfile.rotation()], ids=["static", "rotation"]
)
def test_nees_inside_bounds_when_sensor_matches_and_outside_when_understated(profile):
    # R runs, n states: R * ANEES(t) ~ chi2(R n) for a consistent filter.  The time average of
    # ANEES over 60 evaluation times is far less noisy than one time, so it must sit inside the
    # one-time 95 % bounds; a sensor 2x noisier than the model raises the NEES about 4x.
    runs, duration = 24, 600.0
    ok = consistency_monte_carlo(NOISE, profile=profile, duration_s=duration, runs=runs, rng=11)
    lo, hi = ok.bounds
    assert ok.n_states == 3 + 6
    assert ok.consistent and lo < ok.mean_anees < hi
    assert ok.fraction_inside >= 0.8
    lo3, hi3 = ok.bounds_attitude
    assert lo3 < ok.mean_anees_attitude < hi3
    bad = consistency_monte_carlo(
        NOISE, profile=profile, duration_s=duration, runs=runs, sensor_scale=2.0, rng=11
    )
    assert not bad.consistent and bad.mean_anees > 2 * hi
    assert bad.fraction_inside == 0.0
    # tilt: predicted sqrt(P_xx + P_yy) against the simulated RMS over the second half; each run
    # gives ~10 independent tilt errors per axis there (filter time constant ~15 s), so the RMS has
    # >= 2 * 24 * 10 = 480 degrees of freedom: relative sd <= 1/sqrt(2 * 480) = 3.2 %, 5 sd = 16 %
    assert ok.tilt_rms_simulated == pytest.approx(ok.tilt_rms_predicted, rel=0.16)
    assert bad.tilt_rms_simulated > 1.5 * bad.tilt_rms_predicted


def _drift_within_monte_carlo_scatter(duration_s: float, runs: int = 40):
    # Without magnetometer the heading drifts; the covariance predicts the drift std.  The RMS
    # of R independent Gaussian drifts gives R rms^2 / sigma^2 ~ chi2(R): the prediction must lie
    # in the 99.9 % interval (0.1 % false failure for any seed).
    res = consistency_monte_carlo(NOISE, duration_s=duration_s, runs=runs, rng=5)
    ratio2 = runs * res.heading_drift_simulated**2 / res.heading_drift_predicted**2
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], runs)
    assert lo < ratio2 < hi
    return res


def test_heading_drift_predicted_within_monte_carlo_scatter():
    res = _drift_within_monte_carlo_scatter(900.0)
    # Heading is unobservable when static, so the prediction is the open-loop angle error of the
    # (nearly vertical, tilt 3.6 deg) z gyro over T = 900 s: N^2 T + K^2 T^3/3 (docs/theory.md
    # §6.5)
    # + a stationary GM: 2 sigma^2 Tc (T - Tc (1 - e^(-T/Tc))) + (sigma Tc (1 - e^(-T/Tc)))^2.
    # cos^2(3.6 deg) = 0.996 and the continuous-vs-sampled GM differences are below 1 %.
    gz = NOISE.gyro[2]
    s, tc = gz.gauss_markov[0]
    T = res.duration_s
    e = 1 - math.exp(-T / tc)
    var = (
        gz.noise_density**2 * T
        + gz.bias_random_walk**2 * T**3 / 3
        + 2 * s**2 * tc * (T - tc * e)
        + (s * tc * e) ** 2
    )
    assert res.heading_drift_predicted == pytest.approx(math.sqrt(var), rel=0.01)
    assert res.heading_drift_per_hour_predicted > res.heading_drift_predicted


def test_heading_drift_of_a_short_run_is_the_rotation_about_the_vertical():
    # On this body, tilted 3.6 deg, the Euler heading's error also holds tan(3.6 deg) x the tilt
    # error, which the gravity updates remove within seconds: its variance first falls by about
    # tan^2(3.6 deg) (1 deg)^2 = 1.2e-6 rad^2, more than 36 s of drift add (~1e-6 rad^2).  The
    # drift compared is the rotation about the vertical, which the accelerometer cannot see; the
    # prediction lies in the 99.9 % chi-square interval of the simulated RMS as on long runs.
    res = _drift_within_monte_carlo_scatter(36.0)
    assert math.isfinite(res.heading_drift_per_hour_predicted)


def test_a_run_shorter_than_the_evaluation_spacing_is_evaluated_more_often():
    # 3 s of 0.1 s filter steps against the default 10 s spacing: 30 steps, evaluated every
    # 30 // MIN_EVALUATIONS = 3 steps (it had no evaluation time at all: an IndexError)
    res = consistency_monte_carlo(NOISE, duration_s=3.0, runs=4, rng=2)
    assert res.times.size == 30 // (30 // MIN_EVALUATIONS)
    assert res.times[-1] == pytest.approx(3.0)
    assert np.isfinite(res.mean_anees) and math.isfinite(res.heading_drift_per_hour_predicted)
    assert "4 runs x 3 s," in res.summary_lines()[0]


def test_a_model_without_bias_states_prints_no_bias_nees():
    white = AxisNoise(noise_density=0.25 * DEG_PER_SQRT_H)
    noise = AhrsNoise(gyro=(white,) * 3, accel_noise_density=(120 * UG,) * 3)
    res = consistency_monte_carlo(noise, duration_s=60.0, runs=4, rng=1)
    assert res.n_states == 3 and math.isnan(res.mean_anees_bias)
    text = "\n".join(res.summary_lines())
    assert "nan" not in text and "biases" not in text and "attitude" in text


def test_a_run_too_long_for_the_memory_is_refused_before_any_array(monkeypatch):
    import imu_model._scratch as scratch

    with pytest.raises(InputError, match="duration_s must be a positive number"):
        consistency_monte_carlo(NOISE, duration_s=math.inf, runs=2)
    # 2 runs x 1 h: 36,000 filter steps of 19 doubles per run, 360,000 samples x 6 doubles:
    # 28.2 MB, more than 80 % of 30 MB
    monkeypatch.setattr(scratch, "memory_available", lambda: 30_000_000)
    with pytest.raises(InputError, match=r"needs about 0.0282 GB of memory, more than the 0.03 GB"):
        consistency_monte_carlo(NOISE, duration_s=3600.0, runs=2)


def test_magnetometer_heading_update_bounds_the_heading_and_stays_consistent():
    res = consistency_monte_carlo(NOISE, duration_s=600.0, runs=24, use_heading=True, rng=3)
    assert res.consistent
    # with heading measurements every 0.1 s of std 0.5 deg the heading error stays well
    # under 0.5 deg
    assert res.info["heading_rms_total_simulated_rad"] < 0.2 * DEG
    # the bounded heading error is what the covariance must predict (not its growth since t = 0,
    # which is dominated by the initial error the updates remove)
    pred, sim, (lo, hi) = res.heading_error
    assert lo <= pred <= hi and res.heading_agrees, (pred, sim, lo, hi)
    assert "heading error (magnetometer updates)" in "\n".join(res.summary_lines())
    free = consistency_monte_carlo(NOISE, duration_s=600.0, runs=24, rng=3)
    assert (
        free.info["heading_rms_total_simulated_rad"]
        > 3 * res.info["heading_rms_total_simulated_rad"]
    )
