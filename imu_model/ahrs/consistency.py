"""Monte Carlo consistency of the attitude filter with the noise model.

:func:`consistency_monte_carlo` runs many filters in lock-step on simulated truth
(static or constant-rate rotation) and reports the average NEES of the attitude and
bias errors against its chi-square bounds (Bar-Shalom, Li & Kirubarajan 2001, §5.4),
the tilt error, and the heading drift predicted by the covariance and measured.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..exceptions import InputError
from ..progress import ProgressCallback
from ..sim.discrete import simulate_model_states
from ..stats import chi2_quantiles, deviation_interval
from ..units import DEG
from ._compiled import mc_run
from .filter import (
    DEFAULT_ATTITUDE_SIGMA,
    F_N,
    GYROS,
    AhrsNoise,
    TruthProfile,
    check_int,
    initial_covariance,
    step_model,
)
from .rotations import heading_of, quat_from_rotvec, quat_multiply, quat_to_dcm

__all__ = ["AhrsConsistency", "consistency_monte_carlo", "MIN_EVALUATIONS"]

#: Fewest evaluation times of a run (the NEES averages; the drift's law over the last quarter).
MIN_EVALUATIONS = 8


@dataclass(frozen=True, kw_only=True, eq=False)
class AhrsConsistency:
    """Result of :func:`consistency_monte_carlo` (angles in rad, times in s).

    Attributes
    ----------
    runs, n_states : int
        Monte Carlo runs and error-state dimension (3 attitude + bias states).
    state_names : tuple of str
    profile : TruthProfile
    duration_s, sample_rate_hz, filter_step_s : float
    sensor_scale : float
        Simulated sensor noise / model noise (1: the sensor matches the model).
    with_heading : bool
        Whether the magnetometer heading update ran.
    times : ndarray
        Times of the NEES evaluations.
    anees, anees_attitude, anees_bias : ndarray
        Average NEES over the runs at each time (full state, attitude, biases).
    bounds, bounds_attitude, bounds_bias : (float, float)
        Two-sided 95 % chi-square bounds of an average NEES at one time:
        ``chi2(R n).ppf([0.025, 0.975]) / R``.
    mean_anees, mean_anees_attitude, mean_anees_bias : float
        Time averages of the above.
    fraction_inside : float
        Fraction of evaluation times whose full-state ANEES is inside ``bounds``.
    consistent : bool
        ``mean_anees`` lies inside ``bounds`` (the time average is much less
        noisy than one time, so a consistent filter passes comfortably and a
        model that understates the noise 2x does not).
    tilt_rms_predicted, tilt_rms_simulated : float
        RMS tilt (roll/pitch) error over the second half of the run:
        ``sqrt(P_xx + P_yy)`` and the simulated ``|dtheta_xy|``.
    heading_drift_predicted : float
        Growth of the std of the attitude error about the vertical over the run,
        ``sqrt(P_zz(T) - P_zz(0))`` (navigation-frame error; on a tilted body the
        Euler heading's error also follows the tilt error, which is not drift).
    heading_drift_simulated : float
        RMS over the runs of ``dtheta_z(T) - dtheta_z(0)``.
    heading_drift_interval : (float, float)
        95 % interval of the true drift std given the simulated RMS
        (chi-square with ``runs`` degrees of freedom): the Monte Carlo scatter.
    heading_drift_per_hour_predicted : float
        Predicted heading std growth after one hour (from the covariance
        history; extrapolated as the drift's own law if the run is shorter).
    heading_sigma_predicted, heading_rms_simulated : ndarray
        Heading std and RMS heading error at ``times`` (drift since t = 0).
    """

    runs: int
    n_states: int
    state_names: tuple[str, ...]
    profile: TruthProfile
    duration_s: float
    sample_rate_hz: float
    filter_step_s: float
    sensor_scale: float
    with_heading: bool
    times: FloatArray
    anees: FloatArray
    anees_attitude: FloatArray
    anees_bias: FloatArray
    bounds: tuple[float, float]
    bounds_attitude: tuple[float, float]
    bounds_bias: tuple[float, float]
    mean_anees: float
    mean_anees_attitude: float
    mean_anees_bias: float
    fraction_inside: float
    consistent: bool
    tilt_rms_predicted: float
    tilt_rms_simulated: float
    heading_drift_predicted: float
    heading_drift_simulated: float
    heading_drift_interval: tuple[float, float]
    heading_drift_per_hour_predicted: float
    heading_sigma_predicted: FloatArray
    heading_rms_simulated: FloatArray
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def heading_drift_agrees(self) -> bool:
        """The predicted drift lies inside the Monte Carlo interval of the simulated one."""
        lo, hi = self.heading_drift_interval
        return lo <= self.heading_drift_predicted <= hi

    @property
    def heading_error(self) -> tuple[float, float, tuple[float, float]]:
        """Heading error at the end of the run: predicted std, simulated RMS, 95 % MC interval of
        the RMS.

        With a magnetometer the heading is bounded and its "drift since t = 0"
        mixes two nearly independent errors; this is the number to compare then.
        """
        pred = float(self.info["heading_sigma_total_predicted_rad"])
        sim = float(self.info["heading_rms_total_simulated_rad"])
        return pred, sim, _rms_interval(sim, self.runs)

    @property
    def heading_agrees(self) -> bool:
        """The filter's heading prediction inside the Monte Carlo interval: the drift without a
        magnetometer, the heading error itself with one."""
        if not self.with_heading:
            return self.heading_drift_agrees
        pred, _, (lo, hi) = self.heading_error
        return lo <= pred <= hi

    def to_dict(self) -> dict[str, Any]:
        """Every number, SI (rad, s), plus degree versions of the headline figures."""
        d = {
            "runs": self.runs,
            "n_states": self.n_states,
            "state_names": list(self.state_names),
            "profile": {
                "kind": self.profile.kind,
                "initial_euler_rad": list(self.profile.initial_euler),
                "rate_rad_s": self.profile.rate,
                "axis": list(self.profile.axis),
            },
            "duration_s": self.duration_s,
            "sample_rate_hz": self.sample_rate_hz,
            "filter_step_s": self.filter_step_s,
            "sensor_scale": self.sensor_scale,
            "with_heading": self.with_heading,
            "nees": {
                "mean_anees": self.mean_anees,
                "bounds95": list(self.bounds),
                "mean_anees_attitude": self.mean_anees_attitude,
                "bounds95_attitude": list(self.bounds_attitude),
                "mean_anees_bias": self.mean_anees_bias,
                "bounds95_bias": list(self.bounds_bias),
                "fraction_inside": self.fraction_inside,
                "consistent": self.consistent,
                "times_s": self.times.tolist(),
                "anees": self.anees.tolist(),
                "anees_attitude": self.anees_attitude.tolist(),
                "anees_bias": self.anees_bias.tolist(),
            },
            "tilt_rms_predicted_rad": self.tilt_rms_predicted,
            "tilt_rms_simulated_rad": self.tilt_rms_simulated,
            "tilt_rms_predicted_deg": self.tilt_rms_predicted / DEG,
            "tilt_rms_simulated_deg": self.tilt_rms_simulated / DEG,
            "heading_drift_predicted_rad": self.heading_drift_predicted,
            "heading_drift_simulated_rad": self.heading_drift_simulated,
            "heading_drift_interval95_rad": list(self.heading_drift_interval),
            "heading_drift_predicted_deg": self.heading_drift_predicted / DEG,
            "heading_drift_simulated_deg": self.heading_drift_simulated / DEG,
            "heading_drift_interval95_deg": [v / DEG for v in self.heading_drift_interval],
            "heading_drift_agrees": self.heading_drift_agrees,
            "heading_error_interval95_rad": list(self.heading_error[2]),
            "heading_agrees": self.heading_agrees,
            "heading_drift_per_hour_predicted_deg": self.heading_drift_per_hour_predicted / DEG,
            "heading_sigma_predicted_rad": self.heading_sigma_predicted.tolist(),
            "heading_rms_simulated_rad": self.heading_rms_simulated.tolist(),
        }
        d.update(self.info)
        return d

    def summary_lines(self) -> list[str]:
        """The headline numbers as text (degrees)."""
        lo, hi = self.bounds
        hlo, hhi = self.heading_drift_interval
        mag = "with magnetometer" if self.with_heading else "no magnetometer"
        hours = self.duration_s / 3600
        span = f"{hours:.2f} h" if hours >= 0.1 else f"{self.duration_s:.3g} s"
        agrees = "agrees" if self.heading_agrees else "DISAGREES"
        out = [
            f"AHRS Monte Carlo: {self.runs} runs x {span}, {self.profile.kind} profile,"
            f" {mag}, sensor noise x{self.sensor_scale:g} of the model",
            f"  average NEES {self.mean_anees:.2f} (95 % bounds {lo:.2f}-{hi:.2f},"
            f" {self.n_states} states): {'consistent' if self.consistent else 'NOT consistent'};"
            f" attitude {self.mean_anees_attitude:.2f}"
            + (
                f", biases {self.mean_anees_bias:.2f}"
                if math.isfinite(self.mean_anees_bias)
                else ""
            )
            + ";"
            f" {100 * self.fraction_inside:.0f} % of times inside",
            f"  roll/pitch (tilt) error RMS: predicted {self.tilt_rms_predicted / DEG:.4f} deg,"
            f" simulated {self.tilt_rms_simulated / DEG:.4f} deg",
        ]
        if self.with_heading:
            pred, sim, (elo, ehi) = self.heading_error
            out.append(
                f"  heading error (magnetometer updates) at {span}: predicted"
                f" {pred / DEG:.3f} deg, simulated {sim / DEG:.3f} deg (95 % MC interval"
                f" {elo / DEG:.3f}-{ehi / DEG:.3f}): {agrees}"
            )
        else:
            out.append(
                f"  heading drift over {span}: predicted"
                f" {self.heading_drift_predicted / DEG:.3f} deg, simulated"
                f" {self.heading_drift_simulated / DEG:.3f} deg (95 % MC interval"
                f" {hlo / DEG:.3f}-{hhi / DEG:.3f}): {agrees};"
                f" predicted per hour {self.heading_drift_per_hour_predicted / DEG:.3f} deg"
            )
        return out


def _rms_interval(rms: float, runs: int) -> tuple[float, float]:
    """95 % interval of the true std given the RMS of ``runs`` zero-mean draws (chi-square,
    ``runs`` dof)."""
    lo, hi = deviation_interval(rms, float(runs))
    return float(lo), float(hi)


def _chi2_bounds(runs: int, dof: int) -> tuple[float, float]:
    lo, hi = chi2_quantiles(float(runs * dof))
    return float(lo / runs), float(hi / runs)


def consistency_monte_carlo(
    noise: AhrsNoise,
    *,
    profile: TruthProfile | None = None,
    duration_s: float = 3600.0,
    sample_rate_hz: float = 100.0,
    runs: int = 50,
    update_every: int = 10,
    sensor_scale: float = 1.0,
    use_heading: bool = False,
    nees_every_s: float = 10.0,
    initial_attitude_sigma: Sequence[float] = DEFAULT_ATTITUDE_SIGMA,
    rng=None,
    progress: ProgressCallback | None = None,
) -> AhrsConsistency:
    """Run the attitude filter on simulated truth many times and check its consistency.

    Parameters
    ----------
    noise : AhrsNoise
        The model the filter uses.
    profile : TruthProfile, optional
        True attitude history (default static).
    duration_s, sample_rate_hz : float
        Length and sample rate of each simulated run.
    runs : int
        Monte Carlo runs (the filters run in lock-step, vectorized).
    update_every : int
        Samples per filter step (gravity update at the end of each step).
    sensor_scale : float
        The simulated sensor's noise amplitudes are ``sensor_scale`` times
        the model's (2: the model understates the noise 2x).
    use_heading : bool
        Run the magnetometer heading update (needs ``noise.heading_noise``).
    nees_every_s : float
        Spacing of the NEES evaluations (shorter on a run of fewer than
        :data:`MIN_EVALUATIONS` of them).
    initial_attitude_sigma : (3,) float
        Initial attitude error std (rad); each run draws its error from it.
    rng : numpy.random.Generator, int or None

    Returns
    -------
    AhrsConsistency

    Notes
    -----
    The gyro error of every run is drawn from the discrete model
    (:func:`~imu_model.sim.discrete.simulate_model_states`) with the true
    bias states recorded at each filter step; the accelerometer measures the
    true gravity direction plus white noise of density ``N_a``; the heading
    measurement (if used) the true heading plus white noise.  With a
    consistent filter, ``R * ANEES(t) ~ chi2(R n)`` at each time.
    """
    rng = np.random.default_rng(rng)
    profile = profile or TruthProfile.static()
    runs = check_int("runs", runs, 2)
    every = check_int("update_every", update_every)
    if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        raise InputError(f"sample_rate_hz must be positive; got {sample_rate_hz!r}")
    if not (math.isfinite(sensor_scale) and sensor_scale > 0):
        raise InputError(f"sensor_scale must be positive; got {sensor_scale!r}")
    if use_heading and noise.heading_noise is None:
        raise InputError("use_heading needs AhrsNoise.heading_noise (the magnetometer heading std)")
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise InputError(f"duration_s must be a positive number of seconds; got {duration_s!r}")
    dt = 1.0 / float(sample_rate_hz)
    step_s = every * dt
    _check_memory(runs, float(duration_s) / step_s, every)
    n_steps = int(round(float(duration_s) / step_s))
    if n_steps < 2:
        raise InputError(
            f"duration_s = {duration_s!r} is shorter than two filter steps of {step_s:g} s"
        )
    n_samples = n_steps * every
    # a run shorter than MIN_EVALUATIONS spacings is evaluated more often: the averages and the
    # drift's growth law (the last quarter's, for the per-hour figure) need several times
    eval_every = max(1, min(int(round(float(nees_every_s) / step_s)), n_steps // MIN_EVALUATIONS))
    sm = step_model(noise, dt, every)
    n = 3 + sm.n_bias
    sensor = noise.scaled(sensor_scale)
    sensor_models = dict(zip(GYROS, sensor.gyro_models(dt), strict=True))

    # truth: gyro errors (per-step angle sums) and bias states at step boundaries
    dangle = np.empty((runs, n_steps, 3))
    bias_true = np.empty((runs, n_steps + 1, sm.n_bias))
    children = rng.spawn(runs + 1)
    for r in range(runs):
        rates, states = simulate_model_states(
            sensor_models, n_samples=n_samples, record_every=every, rng=children[r]
        )
        st = np.concatenate([states[a] for a in GYROS], axis=1)
        rw = np.flatnonzero(np.concatenate([m.is_random_walk for m in sensor_models.values()]))
        if rw.size and sensor.rw_bias_sigma0 > 0:
            # a turn-on bias: a constant offset of the random-walk states (and of the rates they
            # feed)
            off = children[r].standard_normal(rw.size) * sensor.rw_bias_sigma0
            st[:, rw] += off
            np.add.at(rates, (slice(None), sm.axis_of_state[rw]), off)
        bias_true[r] = st
        dangle[r] = rates.reshape(n_steps, every, 3).sum(axis=1) * dt
        if progress is not None:
            progress("AHRS Monte Carlo: simulate", 0.3 * (r + 1) / runs)
    g = children[runs]
    t_steps = np.arange(n_steps + 1) * step_s
    q_true = profile.attitude(t_steps)  # (n_steps + 1, 4)
    dangle += profile.body_rate * step_s  # constant body rate: the exact rotation of each step
    C_true = quat_to_dcm(q_true)
    acc_sd = np.asarray(sensor.accel_noise_density) / math.sqrt(dt)
    f_true = np.einsum("kji,j->ki", C_true[1:], F_N)  # C^T f_n at the end of each step
    acc = f_true[None] + g.standard_normal((runs, n_steps, 3)) * acc_sd
    if use_heading:
        head = (
            heading_of(C_true[1:])[None] + g.standard_normal((runs, n_steps)) * sensor.heading_noise
        )
    else:
        head = np.zeros((runs, n_steps))
    att_sd = np.asarray(initial_attitude_sigma, dtype=np.float64)
    P0 = initial_covariance(sm, initial_attitude_sigma)
    dtheta0 = g.standard_normal((runs, 3)) * att_sd
    q0 = quat_multiply(quat_from_rotvec(-dtheta0), np.broadcast_to(q_true[0], (runs, 4)))
    eval_idx = np.arange(eval_every, n_steps + 1, eval_every, dtype=np.int64)
    if progress is not None:
        progress("AHRS Monte Carlo: filter", 0.3)
    nees, head_err, head_var, tilt, *_ = _run_kernel(
        sm, noise, dt, dangle, acc, head, use_heading, q0, P0, q_true, bias_true, eval_idx
    )
    if progress is not None:
        progress("AHRS Monte Carlo", 1.0)

    times = eval_idx * step_s
    anees = nees[:, :, 0].mean(axis=0)
    bounds = _chi2_bounds(runs, n)
    mean_anees = float(np.mean(anees))
    # heading drift: the growth of the covariance's variance of the rotation about the vertical
    # against the simulated change of that rotation since t = 0.  Not the Euler heading: on a
    # tilted body its error also holds (tan tilt) x the tilt error, which the gravity updates
    # remove within seconds, so its variance first falls while the error changes: the two would
    # disagree on short runs.  The vertical rotation is what the accelerometer cannot see.
    drift = head_err[:, 1:, 1] - head_err[:, :1, 1]
    head_rms = np.sqrt(np.mean(drift**2, axis=0))
    head_sig = np.sqrt(np.maximum(np.mean(head_var[:, 1:, 1] - head_var[:, :1, 1], axis=0), 0.0))
    drift_sim = float(head_rms[-1])
    interval = _rms_interval(drift_sim, runs)
    second_half = times > times[-1] / 2
    return AhrsConsistency(
        runs=runs,
        n_states=n,
        state_names=("dtheta_x", "dtheta_y", "dtheta_z") + sm.names,
        profile=profile,
        duration_s=n_steps * step_s,
        sample_rate_hz=float(sample_rate_hz),
        filter_step_s=step_s,
        sensor_scale=float(sensor_scale),
        with_heading=bool(use_heading),
        times=times,
        anees=anees,
        anees_attitude=nees[:, :, 1].mean(axis=0),
        anees_bias=nees[:, :, 2].mean(axis=0) if sm.n_bias else np.full(times.shape, np.nan),
        bounds=bounds,
        bounds_attitude=_chi2_bounds(runs, 3),
        bounds_bias=_chi2_bounds(runs, sm.n_bias) if sm.n_bias else (math.nan, math.nan),
        mean_anees=mean_anees,
        mean_anees_attitude=float(np.mean(nees[:, :, 1])),
        mean_anees_bias=float(np.mean(nees[:, :, 2])) if sm.n_bias else math.nan,
        fraction_inside=float(np.mean((anees >= bounds[0]) & (anees <= bounds[1]))),
        consistent=bool(bounds[0] <= mean_anees <= bounds[1]),
        tilt_rms_predicted=math.sqrt(float(np.mean(tilt[:, second_half, 1]))),
        tilt_rms_simulated=math.sqrt(float(np.mean(tilt[:, second_half, 0]))),
        heading_drift_predicted=float(head_sig[-1]),
        heading_drift_simulated=drift_sim,
        heading_drift_interval=interval,
        heading_drift_per_hour_predicted=_per_hour(times, head_sig),
        heading_sigma_predicted=head_sig,
        heading_rms_simulated=head_rms,
        info={
            "heading_sigma_total_predicted_rad": float(np.sqrt(np.mean(head_var[:, -1, 0]))),
            "heading_rms_total_simulated_rad": float(np.sqrt(np.mean(head_err[:, -1, 0] ** 2))),
        },
    )


def _check_memory(runs: int, n_steps: float, every: int) -> None:
    """Refuse a Monte Carlo whose arrays exceed the memory available (before any is made)."""
    from .._scratch import memory_available

    # per run and filter step: angle increments, accelerometer (and its draw), heading, and up
    # to three bias states per gyro; per sample of one run: its simulated rates twice
    need = 8.0 * (runs * n_steps * (10 + 3 * 3) + 6 * n_steps * every)
    avail = memory_available()
    if need > 0.8 * avail:
        raise InputError(
            f"the AHRS Monte Carlo of {runs} runs x {n_steps * every:.3g} samples needs about"
            f" {need / 1e9:.3g} GB of memory, more than the {avail / 1e9:.3g} GB available:"
            " shorter runs or fewer"
        )


def _run_kernel(sm, noise, dt, dangle, acc, head, use_heading, q0, P0, q_true, bias_true, eval_idx):
    """Run the compiled filter loop for every run, two runs at a time (it releases the GIL).

    Returns per run: NEES (n_eval, 3), heading error and variance (n_eval + 1, 2: the Euler
    heading, the rotation about the vertical), tilt (n_eval, 2), final quaternion, biases and
    covariance.
    """
    from concurrent.futures import ThreadPoolExecutor

    runs = dangle.shape[0]
    n = 3 + sm.n_bias
    n_eval = eval_idx.shape[0]
    d_bb = np.diag(sm.A_bb).copy()
    q_bb = np.diag(sm.Q_bb).copy()
    if not (
        np.allclose(sm.A_bb, np.diag(d_bb), rtol=0, atol=0)
        and np.allclose(sm.Q_bb, np.diag(q_bb), rtol=0, atol=0)
    ):
        raise InputError(
            "the filter's bias states must be independent (diagonal Phi and Qd blocks)"
        )
    nees = np.zeros((runs, n_eval, 3))
    head_err = np.zeros((runs, n_eval + 1, 2))
    head_var = np.zeros((runs, n_eval + 1, 2))
    tilt = np.zeros((runs, n_eval, 2))
    q_out = np.array(q0, dtype=np.float64, order="C")
    P_out = np.zeros((runs, n, n))
    c = np.ascontiguousarray
    r_acc = c(np.asarray(noise.accel_noise_density) ** 2 / dt)
    r_head = float(noise.heading_noise**2) if noise.heading_noise is not None else 1.0
    a_tb, q_tt, q_tb, P0, q_true, eval_idx = (
        c(sm.a_tb),
        c(sm.q_tt),
        c(sm.q_tb),
        c(P0),
        c(q_true),
        c(eval_idx),
    )

    def one(r: int) -> None:
        mc_run(
            c(dangle[r]),
            c(acc[r]),
            c(head[r]),
            bool(use_heading),
            q_out[r],
            P0,
            a_tb,
            q_tt,
            q_tb,
            d_bb,
            q_bb,
            r_acc,
            r_head,
            q_true,
            c(bias_true[r]),
            eval_idx,
            nees[r],
            head_err[r],
            head_var[r],
            tilt[r],
            P_out[r],
        )

    one(0)  # compile (or load from cache) once before the threads start
    with ThreadPoolExecutor(max_workers=2) as pool:
        list(pool.map(one, range(1, runs)))
    return nees, head_err, head_var, tilt, q_out, P_out


def _per_hour(times: np.ndarray, sigma: np.ndarray) -> float:
    """The predicted heading std growth at t = 1 h (interpolated, or extrapolated on a log-log
    line)."""
    if times[-1] >= 3600.0:
        return float(np.interp(3600.0, times, sigma))
    ok = (sigma > 0) & (times >= times[-1] / 4)
    if ok.sum() < 2:
        return math.nan
    # the drift grows as t^p (p = 1/2 white, 1 bias, 3/2 random walk); extend the last quarter's law
    p = np.polyfit(np.log(times[ok]), np.log(sigma[ok]), 1)
    return float(np.exp(np.polyval(p, math.log(3600.0))))
