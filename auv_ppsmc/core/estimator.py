"""The state estimator between the navigation measurements and the controller (and observer).

What a real vehicle runs anyway: a model-aided Kalman filter that turns the delivered
navigation values (noisy, biased, late, sometimes stale) into the smooth, latency-compensated
state the high-gain PP-SMC needs. It is not part of the paper (which assumes perfect
measurements); with ``estimator.enabled: false`` the measurements pass through unchanged.

Model, per earth-frame axis i (x, y, z, roll, pitch, yaw) and per tick dt, state
``s = [p, v, d]`` (p = eta_i, v = eta_dot_i, d = an acceleration the model does not explain):

    p+ = p + dt v + dt^2/2 (a + d),   v+ = v + dt (a + d),   d+ = d + w_d

with the input ``a = f_0(eta_hat, nu_hat, tau)_i``, the nominal model's earth acceleration under
the wrench tau applied over the tick (paper eq. 22's f_0, the same function as the observer's),
process noise: an unmodelled acceleration held over the tick, std ``accel_std_i`` (covariance
``accel_std^2 g g^T``, g = [dt^2/2, dt, 0]), and a random walk of d, std ``disturbance_walk_i``
per sqrt(s). Measurements: ``p_m = eta_m,i`` (variance ``eta_std_i^2``) and the earth rate
``v_m = (J(eta_m) nu_m)_i`` (variance ``sum_j J_ij^2 nu_std_j^2``, the body-velocity noise
rotated into the earth frame); scalar sequential Kalman updates, the axes treated as independent.

Latency: the pose arrives ``d_p = round(pose_latency_s / dt)`` ticks late, the twist ``d_v``
ticks late (the known delays of the navigation suite). The filter runs delayed, at tick
``m = k - D`` (D = max(d_p, d_v)), where both measurements of that instant are in (the faster
one is buffered), and its state is then predicted forward over the D ticks to ``t_k`` with the
stored inputs ``a_m, ..., a_{k-1}`` (exact for the linear model; the covariance is not needed
there). Output: ``eta_hat = p``, ``eta_dot_hat = v`` and ``nu_hat = J(eta_hat)^-1 v``.

Stale values: a channel whose delivered value equals its previous one (a driver that skipped a
message, a DVL that lost bottom lock and holds its last ping, a sensor sampling slower than the
loop) is treated as missing: no update, prediction only. "Equal" is within
``STALE_RTOL`` = 1e-12 relative: the pose travels through the graph as a quaternion, whose
round trip moves a held angle by an ulp when the others change. A channel held for more than
``stale_ticks`` ticks is accepted again every tick (a coarsely quantised channel that really is
constant). The earth rate of an axis needs all three body channels it mixes to be new. The
test is on the values the consumer receives, so the node graph computes the same as the
offline simulator.
"""

from dataclasses import dataclass
import functools
import struct

import numpy as np

from auv_ppsmc.core._jit import njit, rows
from auv_ppsmc.core._settings import from_group
from auv_ppsmc.core.frames import jacobian_into, jacobian_inv_into, matvec
from auv_ppsmc.core.navigation import CHANNEL
from auv_ppsmc.core.vehicle import nominal_earth_acceleration_into

_PACK6 = struct.Struct('6d').pack_into

#: Relative tolerance of "the same value as last tick" (a stale channel), see the docstring.
STALE_RTOL = 1e-12
#: Components of an axis's filter state s (and of its covariance P): position, rate, d.
KF = rows('KalmanRow', 'p v d')
#: Rows of the kernel's table (:meth:`EstimatorGains.table`): the pose variance (floored), the
#: unmodelled acceleration std, the disturbance walk, the initial std of d.
TABLE = rows('EstimatorRow', 'eta_var accel_std disturbance_walk disturbance_std0')
#: The two known delays in ticks (:meth:`EstimatorGains.delays`).
DELAY = rows('DelayRow', 'pose twist')


@dataclass(frozen=True)
class EstimatorGains:
    """``estimator.*``: the filter's assumptions about the navigation suite and the model."""

    enabled: bool
    eta_std: np.ndarray            # (6,) m, rad: white error of the delivered pose
    nu_std: np.ndarray             # (6,) m/s, rad/s: white error of the delivered velocity
    accel_std: np.ndarray          # (6,) m/s^2, rad/s^2: unmodelled acceleration
    disturbance_walk: np.ndarray   # (6,) random walk of d per sqrt(s)
    disturbance_std0: float        # initial std of d
    pose_latency_s: float
    twist_latency_s: float
    stale_ticks: int

    @classmethod
    def from_settings(cls, settings):
        return from_group(cls, settings, 'estimator')

    def delays(self, dt):
        """(d_p, d_v) in whole ticks, fields DELAY."""
        return type(DELAY)(pose=int(round(self.pose_latency_s / dt)),
                           twist=int(round(self.twist_latency_s / dt)))

    def table(self):
        """(len(TABLE), 6), rows TABLE."""
        return np.ascontiguousarray(np.stack(type(TABLE)(
            eta_var=np.maximum(self.eta_std, 1e-9) ** 2, accel_std=self.accel_std,
            disturbance_walk=self.disturbance_walk,
            disturbance_std0=np.full(6, self.disturbance_std0))), dtype=np.float64)


# --- per-axis Kalman filter kernels -------------------------------------------------------------
@njit
def predict_axis(s, p, a, dt, q_acc, q_walk):
    """One tick of the model: s <- F s + g a, P <- F P F^T + Q (in place, one axis; s and P
    in the order KF)."""
    h2 = 0.5 * dt * dt
    acc = a + s[KF.d]
    s[KF.p] = s[KF.p] + dt * s[KF.v] + h2 * acc
    s[KF.v] = s[KF.v] + dt * acc
    f = ((1.0, dt, h2), (0.0, 1.0, dt), (0.0, 0.0, 1.0))
    fp = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            fp[i, j] = f[i][0] * p[0, j] + f[i][1] * p[1, j] + f[i][2] * p[2, j]
    g = (h2, dt, 0.0)
    for i in range(3):
        for j in range(3):
            p[i, j] = (fp[i, 0] * f[j][0] + fp[i, 1] * f[j][1] + fp[i, 2] * f[j][2]
                       + q_acc * g[i] * g[j])
    p[KF.d, KF.d] += q_walk


@njit
def update_axis(s, p, z, r, row):
    """Scalar Kalman update with measurement z = s[row] + noise of variance r (in place; row
    KF.p or KF.v)."""
    innov = z - s[row]
    var = p[row, row] + r
    if not var > 0.0:
        return
    k0, k1, k2 = p[0, row] / var, p[1, row] / var, p[2, row] / var
    s[0] += k0 * innov
    s[1] += k1 * innov
    s[2] += k2 * innov
    prow = (p[row, 0], p[row, 1], p[row, 2])
    for j in range(3):
        p[0, j] -= k0 * prow[j]
        p[1, j] -= k1 * prow[j]
        p[2, j] -= k2 * prow[j]
    for i in range(3):                          # keep P symmetric
        for j in range(i + 1, 3):
            m = 0.5 * (p[i, j] + p[j, i])
            p[i, j] = m
            p[j, i] = m


@njit
def _rate_measurement(eta, nu, nu_var, j, out_v, out_r):
    """Earth rates J(eta) nu and their variances sum_j J_ij^2 var_j."""
    jacobian_into(eta, j)
    matvec(j, nu, out_v)
    for i in range(6):
        acc = 0.0
        for m in range(6):
            acc += j[i, m] * j[i, m] * nu_var[m]
        out_r[i] = acc


@njit
def estimator_step_batch(k, eta_m, nu_m, tau_prev, table, nu_var, delays, stale_ticks, dt,
                         model, s_f, p_f, acc_buf, meas_buf, new_buf, last, repeats,
                         eta_hat, nu_hat, eta_dot_hat):
    """One tick of the filter for a (B, 6) batch (all state arrays updated in place).

    ``eta_hat``, ``nu_hat`` hold the estimate of tick k - 1 on entry (the input a_{k-1} is
    formed from them and ``tau_prev``) and of tick k on return; ``eta_dot_hat`` = J nu_hat.
    ``meas_buf`` (depth, B, 12) and ``new_buf`` (depth, B, 12) are the delivered values and
    their freshness by tick (channels in the order navigation.CHANNEL: eta, then nu),
    ``acc_buf`` (depth, B, 6) the inputs a_j, depth = D + 1; ``s_f`` (B, 6, 3) and ``p_f``
    (B, 6, 3, 3) the filter states and covariances (order KF), ``table`` rows TABLE,
    ``delays`` fields DELAY.
    """
    d_p, d_v = delays[DELAY.pose], delays[DELAY.twist]
    big_d = max(d_p, d_v)
    depth = acc_buf.shape[0]
    work = np.empty((8, 6))
    j, j_dot, r3 = np.empty((6, 6)), np.empty((6, 6)), np.empty((3, 3))
    a = np.empty(6)
    v_m = np.empty(6)
    r_v = np.empty(6)
    z = np.empty(12)
    s = np.empty(3)
    for b in range(eta_m.shape[0]):
        for c in range(6):
            z[CHANNEL.x + c] = eta_m[b, c]
            z[CHANNEL.u + c] = nu_m[b, c]
        slot = k % depth
        for c in range(12):                      # stale detection on the delivered values
            if k == 0:
                new = True
                repeats[b, c] = 0
            elif np.abs(z[c] - last[b, c]) <= STALE_RTOL * max(1.0, np.abs(z[c])):
                repeats[b, c] += 1
                new = repeats[b, c] > stale_ticks
            else:
                repeats[b, c] = 0
                new = True
            last[b, c] = z[c]
            meas_buf[slot, b, c] = z[c]
            new_buf[slot, b, c] = new
        if k == 0:
            _rate_measurement(z[:CHANNEL.u], z[CHANNEL.u:], nu_var, j, v_m, r_v)
            for i in range(6):
                s_f[b, i, KF.p] = z[CHANNEL.x + i]
                s_f[b, i, KF.v] = v_m[i]
                s_f[b, i, KF.d] = 0.0
                for m in range(3):
                    for n in range(3):
                        p_f[b, i, m, n] = 0.0
                p_f[b, i, KF.p, KF.p] = table[TABLE.eta_var, i]
                p_f[b, i, KF.v, KF.v] = max(r_v[i], 1e-18)
                p_f[b, i, KF.d, KF.d] = table[TABLE.disturbance_std0, i] ** 2
                eta_hat[b, i] = z[CHANNEL.x + i]
                eta_dot_hat[b, i] = v_m[i]
                nu_hat[b, i] = z[CHANNEL.u + i]
            for m in range(depth):
                for i in range(6):
                    acc_buf[m, b, i] = 0.0
                for c in range(12):
                    meas_buf[m, b, c] = z[c]
                    new_buf[m, b, c] = True
            continue
        # the input over the last tick, from the last estimate and the applied wrench
        nominal_earth_acceleration_into(eta_hat[b], nu_hat[b], tau_prev[b], model, work, j,
                                        j_dot, r3, a)
        for i in range(6):
            acc_buf[(k - 1) % depth, b, i] = a[i]
        m_tick = k - big_d                       # the delayed filter's instant
        if m_tick >= 1:
            for i in range(6):
                predict_axis(s_f[b, i], p_f[b, i], acc_buf[(m_tick - 1) % depth, b, i], dt,
                             table[TABLE.accel_std, i] ** 2,
                             table[TABLE.disturbance_walk, i] ** 2 * dt)
            ps = (m_tick + d_p) % depth          # pose of instant m (arrived at m + d_p)
            ts = (m_tick + d_v) % depth          # twist of instant m
            _rate_measurement(meas_buf[ps, b, :CHANNEL.u], meas_buf[ts, b, CHANNEL.u:], nu_var,
                              j, v_m, r_v)
            lin_new = (new_buf[ts, b, CHANNEL.u] and new_buf[ts, b, CHANNEL.v]
                       and new_buf[ts, b, CHANNEL.w])
            ang_new = (new_buf[ts, b, CHANNEL.p] and new_buf[ts, b, CHANNEL.q]
                       and new_buf[ts, b, CHANNEL.r])
            for i in range(6):
                if new_buf[ps, b, CHANNEL.x + i]:
                    update_axis(s_f[b, i], p_f[b, i], meas_buf[ps, b, CHANNEL.x + i],
                                table[TABLE.eta_var, i], KF.p)
                if (lin_new if i < 3 else ang_new):
                    update_axis(s_f[b, i], p_f[b, i], v_m[i], max(r_v[i], 1e-18), KF.v)
        start = max(m_tick, 0)
        for i in range(6):                       # forward over the latency
            s[KF.p], s[KF.v], s[KF.d] = s_f[b, i, KF.p], s_f[b, i, KF.v], s_f[b, i, KF.d]
            h2 = 0.5 * dt * dt
            for jj in range(start, k):
                acc = acc_buf[jj % depth, b, i] + s[KF.d]
                s[KF.p] = s[KF.p] + dt * s[KF.v] + h2 * acc
                s[KF.v] = s[KF.v] + dt * acc
            eta_hat[b, i] = s[KF.p]
            eta_dot_hat[b, i] = s[KF.v]
        jacobian_inv_into(eta_hat[b], j)
        matvec(j, eta_dot_hat[b], nu_hat[b])


class StateEstimator:
    """The filter for a batch of runs; ``step(k, eta_m, nu_m, tau_prev)`` -> (eta, nu, eta_dot).

    Disabled (``estimator.enabled: false``): the measurements pass through, eta_dot = J nu.
    Call ticks in order from k = 0 (``tau_prev`` is ignored at k = 0).
    """

    def __init__(self, gains, vehicle, dt):
        self.gains = gains
        self.vehicle = vehicle
        self.dt = float(dt)
        self.enabled = gains.enabled
        self.delays = np.array(gains.delays(self.dt), dtype=np.int64)
        self.depth = int(self.delays.max()) + 1
        self.table = gains.table()
        self.nu_var = np.ascontiguousarray(np.maximum(gains.nu_std, 0.0) ** 2)
        self.batch = None
        self._one = (np.zeros((1, 6)), np.zeros((1, 6)), np.zeros((1, 6)))   # step_one's

    @classmethod
    def from_settings(cls, settings, vehicle):
        return cls(EstimatorGains.from_settings(settings), vehicle, 1.0 / settings['rate_hz'])

    def reset(self):
        self.batch = None

    def _allocate(self, nb):
        self.batch = nb
        d = self.depth
        self.s_f = np.zeros((nb, 6, 3))
        self.p_f = np.zeros((nb, 6, 3, 3))
        self.acc_buf = np.zeros((d, nb, 6))
        self.meas_buf = np.zeros((d, nb, 12))
        self.new_buf = np.ones((d, nb, 12), bool)
        self.last = np.zeros((nb, 12))
        self.repeats = np.zeros((nb, 12), np.int64)
        self.eta_hat = np.zeros((nb, 6))
        self.nu_hat = np.zeros((nb, 6))
        self.eta_dot_hat = np.zeros((nb, 6))

    def step(self, k, eta_m, nu_m, tau_prev=None):
        """Estimate (eta, nu, eta_dot) of tick k, each (B, 6), from the values delivered at k."""
        eta_m = np.ascontiguousarray(np.asarray(eta_m, float).reshape(-1, 6))
        nu_m = np.ascontiguousarray(np.asarray(nu_m, float).reshape(-1, 6))
        nb = eta_m.shape[0]
        if not self.enabled:
            from auv_ppsmc.core.frames import earth_rates_batch
            return eta_m, nu_m, earth_rates_batch(eta_m, nu_m)
        if k == 0 or self.batch is None:
            self._allocate(nb)
        tau = (np.zeros((nb, 6)) if tau_prev is None
               else np.ascontiguousarray(np.asarray(tau_prev, float).reshape(-1, 6)))
        estimator_step_batch(int(k), eta_m, nu_m, tau, self.table, self.nu_var, self.delays,
                             int(self.gains.stale_ticks), self.dt, self.vehicle.model,
                             self.s_f, self.p_f, self.acc_buf, self.meas_buf, self.new_buf,
                             self.last, self.repeats, self.eta_hat, self.nu_hat,
                             self.eta_dot_hat)
        return self.eta_hat.copy(), self.nu_hat.copy(), self.eta_dot_hat.copy()

    def step_one(self, k, eta_m, nu_m, tau_prev=None):
        """:meth:`step` of one sample (enabled): six floats each in, three lists of six floats
        out (eta, nu, eta_dot), the inputs packed into arrays kept for it: one kernel call and
        no numpy operation (the observer node's real-time path)."""
        if k == 0 or self.batch != 1:
            self._allocate(1)
        eta_in, nu_in, tau_in = self._one
        _PACK6(eta_in, 0, *eta_m)
        _PACK6(nu_in, 0, *nu_m)
        _PACK6(tau_in, 0, *((0.0,) * 6 if tau_prev is None else tau_prev))
        estimator_step_batch(int(k), eta_in, nu_in, tau_in, self.table, self.nu_var,
                             self.delays, int(self.gains.stale_ticks), self.dt,
                             self.vehicle.model, self.s_f, self.p_f, self.acc_buf,
                             self.meas_buf, self.new_buf, self.last, self.repeats, self.eta_hat,
                             self.nu_hat, self.eta_dot_hat)
        return self.eta_hat.tolist()[0], self.nu_hat.tolist()[0], self.eta_dot_hat.tolist()[0]


def steady_state_gain(dt, eta_var, rate_var, accel_std, walk_std):
    """The stationary Kalman gain K (3 x 2) and covariance (after the update) of one axis with
    both measurements every tick (the discrete algebraic Riccati equation of the model above);
    used by the stability check's linear model. Copies of cached values."""
    k, p = _steady_state_gain(float(dt), float(eta_var), float(rate_var), float(accel_std),
                              float(walk_std))
    return k.copy(), p.copy()


@functools.lru_cache(maxsize=256)
def _steady_state_gain(dt, eta_var, rate_var, accel_std, walk_std):
    from scipy.linalg import solve_discrete_are
    h2 = 0.5 * dt * dt
    f = np.array([[1.0, dt, h2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    g = np.array([h2, dt, 0.0])
    q = accel_std ** 2 * np.outer(g, g)
    q[2, 2] += walk_std ** 2 * dt
    q += 1e-30 * np.eye(3)
    h = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    r = np.diag([eta_var, rate_var])
    p_pred = solve_discrete_are(f.T, h.T, q, r)
    k = p_pred @ h.T @ np.linalg.inv(h @ p_pred @ h.T + r)
    return k, (np.eye(3) - k @ h) @ p_pred
