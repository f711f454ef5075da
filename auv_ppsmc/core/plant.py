"""The simulated vehicle: the true model, the disturbances, and RK4 integration.

State ``x = [eta, nu]`` (..., 12); yaw is integrated as it is (unwrapped). The thrust is held
over a control tick (zero-order hold) while the disturbance varies inside it.

The disturbances depend on time only: their values at the RK4 stage times are evaluated by
core.disturbance (the paper's sinusoids, the current's NED velocity) and handed to the kernels
as tables, one row per stage: ``tau_d`` (body, N and N m) and ``cur = [v_c, v_c_dot]`` (NED).
"""

import numpy as np

from auv_ppsmc.core._jit import as_batch, njit
from auv_ppsmc.core.disturbance import OceanCurrent, paper_disturbance, paper_disturbance_at
from auv_ppsmc.core.frames import (add6, angle_terms, axpy6, earth_rates_of, jacobian_dot_times,
                                   mat3t_vec, rotation, row6, store6, sub6)
from auv_ppsmc.core.vehicle import (M_A, M_INV, ZERO6, Vehicle, bias_force, body_acceleration,
                                    mat6_vec)

_FLOAT64 = np.dtype(np.float64)


# --- per-sample kernels (scalar tuples, see core.frames) --------------------------------------
@njit
def current_in_body(r, cur, nu):
    """nu_c = [R^T v_c, 0] and, along the motion, nu_c_dot = [(R^T v_c) x omega + R^T v_c_dot,
    0] (Fossen 10.2: d/dt R^T v_c = -S(omega) R^T v_c + R^T v_c_dot); ``cur`` = [v_c, v_c_dot]
    (NED)."""
    v_b = mat3t_vec(r, cur[0], cur[1], cur[2])
    r_t_v_dot = mat3t_vec(r, cur[3], cur[4], cur[5])
    w0, w1, w2 = nu[3], nu[4], nu[5]
    nu_c = (v_b[0], v_b[1], v_b[2], 0.0, 0.0, 0.0)
    nu_c_dot = ((v_b[1] * w2 - v_b[2] * w1) + r_t_v_dot[0],
                (v_b[2] * w0 - v_b[0] * w2) + r_t_v_dot[1],
                (v_b[0] * w1 - v_b[1] * w0) + r_t_v_dot[2], 0.0, 0.0, 0.0)
    return nu_c, nu_c_dot


@njit
def true_body_acceleration(model, a, r, nu, tau, tau_d, cur, with_current):
    """nu_dot of the true plant, eq. (4), with the current acting through nu_r = nu - nu_c:
    M^-1 (tau - tau_d - C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r) nu_r - g + M_A nu_c_dot)."""
    if not with_current:
        return body_acceleration(model, a, nu, tau, tau_d)
    nu_c, nu_c_dot = current_in_body(r, cur, nu)
    rhs = add6(sub6(sub6(tau, tau_d), bias_force(model, a, nu, sub6(nu, nu_c))),
               mat6_vec(model, M_A, nu_c_dot))
    return mat6_vec(model, M_INV, rhs)


@njit
def derivative(model, eta, nu, tau, tau_d, cur, with_current):
    """x_dot = (J(eta) nu (eq. 1), nu_dot (eq. 4)) of the true plant, two 6-tuples."""
    a = angle_terms(eta)
    r = rotation(a)
    return (earth_rates_of(a, r, nu),
            true_body_acceleration(model, a, r, nu, tau, tau_d, cur, with_current))


@njit
def rk4(model, eta, nu, tau, h, substeps, tau_d, cur, with_current, first_given, k1_eta,
        k1_nu):
    """Classical RK4 over ``substeps`` steps of length h, tau held:
    k1 = f(t_i, x), k2 = f(t_i + h/2, x + h/2 k1), k3 = f(t_i + h/2, x + h/2 k2),
    k4 = f(t_i + h, x + h k3), x+ = x + h/6 (k1 + 2 k2 + 2 k3 + k4).

    ``tau_d``, ``cur``: one row per stage (4 per step, at t_i, t_i + h/2, t_i + h/2, t_i + h);
    with ``first_given``, (k1_eta, k1_nu) is k1 of the first step. Returns the new (eta, nu).
    """
    for i in range(substeps):
        k_eta, k_nu = ZERO6, ZERO6
        sum_eta, sum_nu = ZERO6, ZERO6
        for stage in range(4):
            if stage == 0:
                eta_s, nu_s = eta, nu
            else:
                c = h if stage == 3 else h / 2
                eta_s, nu_s = axpy6(eta, c, k_eta), axpy6(nu, c, k_nu)
            if stage == 0 and i == 0 and first_given:
                k_eta, k_nu = k1_eta, k1_nu
            else:
                k_eta, k_nu = derivative(model, eta_s, nu_s, tau, row6(tau_d, 4 * i + stage),
                                         row6(cur, 4 * i + stage), with_current)
            if stage == 0:
                sum_eta, sum_nu = k_eta, k_nu
            elif stage == 3:
                sum_eta, sum_nu = add6(sum_eta, k_eta), add6(sum_nu, k_nu)
            else:
                sum_eta, sum_nu = axpy6(sum_eta, 2.0, k_eta), axpy6(sum_nu, 2.0, k_nu)
        eta, nu = axpy6(eta, h / 6, sum_eta), axpy6(nu, h / 6, sum_nu)
    return eta, nu


@njit
def lumped(nominal, a, r, nu, tau, nu_dot):
    """Theta = eta_ddot - f0 (paper eq. 14) from the true plant's nu_dot.

    eta_ddot = J nu_dot + J_dot nu and f0 = J nu_dot_0 + J_dot nu share J_dot nu (same eta,
    nu), so Theta = J (nu_dot - nu_dot_0) with nu_dot_0 = M0^-1 (tau - n0(eta, nu)) of the
    nominal model: the same quantity, without the J_dot nu that cancels.
    """
    return earth_rates_of(a, r, sub6(nu_dot, body_acceleration(nominal, a, nu, tau, ZERO6)))


# --- batch kernels ----------------------------------------------------------------------------
@njit
def _body_acceleration_batch(model, eta, nu, tau, tau_d, cur, with_current):
    out = np.empty(eta.shape)
    for b in range(eta.shape[0]):
        a = angle_terms(row6(eta, b))
        store6(out, b, true_body_acceleration(model, a, rotation(a), row6(nu, b), row6(tau, b),
                                              row6(tau_d, b), row6(cur, b), with_current))
    return out


@njit
def _derivative_batch(model, x, tau, tau_d, cur, with_current):
    out = np.empty(x.shape)
    for b in range(x.shape[0]):
        eta_dot, nu_dot = derivative(model, row6(x, b), row6(x, b, 6), row6(tau, b),
                                     row6(tau_d, b), row6(cur, b), with_current)
        store6(out, b, eta_dot)
        store6(out, b, nu_dot, 6)
    return out


@njit
def rk4_batch(model, x, tau, h, substeps, tau_d, cur, with_current):
    """Plant.step for a (B, 12) batch (see :func:`rk4`)."""
    out = np.empty(x.shape)
    for b in range(x.shape[0]):
        eta, nu = rk4(model, row6(x, b), row6(x, b, 6), row6(tau, b), h, substeps, tau_d, cur,
                      with_current, False, ZERO6, ZERO6)
        store6(out, b, eta)
        store6(out, b, nu, 6)
    return out


@njit
def rk4_one(model, x, tau, t, dt, substeps, scale):
    """Plant.step for one state x (12,) without a current, the paper's disturbance evaluated
    at the RK4 stage times (as Plant.stage_times) in the same call: the next state (12,)."""
    h = dt / substeps
    times = np.empty(4 * substeps)
    for i in range(substeps):                      # the same arithmetic as stage_times
        ti = t + i * h
        times[4 * i], times[4 * i + 1] = ti, ti + h / 2
        times[4 * i + 2], times[4 * i + 3] = ti + h / 2, ti + h
    x_b, tau_b = np.empty((1, 12)), np.empty((1, 6))
    for i in range(12):
        x_b[0, i] = x[i]
    for i in range(6):
        tau_b[0, i] = tau[i]
    return rk4_batch(model, x_b, tau_b, h, substeps, paper_disturbance_at(times, scale),
                     np.zeros((4 * substeps, 6)), False)[0]


@njit
def earth_acceleration_batch(model, x, tau, tau_d, cur, with_current):
    """eta_ddot = J nu_dot + J_dot nu of the true plant for a (B, 12) batch."""
    out = np.empty((x.shape[0], 6))
    for b in range(x.shape[0]):
        eta, nu = row6(x, b), row6(x, b, 6)
        a = angle_terms(eta)
        r = rotation(a)
        nu_dot = true_body_acceleration(model, a, r, nu, row6(tau, b), row6(tau_d, b),
                                        row6(cur, b), with_current)
        store6(out, b, add6(earth_rates_of(a, r, nu_dot), jacobian_dot_times(a, r, nu, nu)))
    return out


@njit
def lumped_disturbance_batch(model, nominal, x, tau, tau_d, cur, with_current):
    """Theta = eta_ddot - f0 (paper eq. 14) for a (B, 12) batch (see :func:`lumped`)."""
    out = np.empty((x.shape[0], 6))
    for b in range(x.shape[0]):
        eta, nu, tau_b = row6(x, b), row6(x, b, 6), row6(tau, b)
        a = angle_terms(eta)
        r = rotation(a)
        nu_dot = true_body_acceleration(model, a, r, nu, tau_b, row6(tau_d, b), row6(cur, b),
                                        with_current)
        store6(out, b, lumped(nominal, a, r, nu, tau_b, nu_dot))
    return out


@njit
def record_and_step_batch(model, nominal, x, tau, alive, advance, h, substeps, tau_d, cur,
                          with_current):
    """One simulator tick of the true plant for a (B, 12) batch, sharing the work:

    the derivative at (t, x) gives the recorded eta_dot = J nu and, with the nominal model,
    Theta (:func:`lumped`); it is also RK4's k1. With ``advance``, the samples where ``alive``
    are stepped (:func:`rk4`), the others keep x. Returns (eta_dot, Theta, next x).
    """
    n = x.shape[0]
    eta_dot, theta, x_next = np.empty((n, 6)), np.empty((n, 6)), x.copy()
    for b in range(n):
        eta, nu, tau_b = row6(x, b), row6(x, b, 6), row6(tau, b)
        a = angle_terms(eta)
        r = rotation(a)
        k1_eta = earth_rates_of(a, r, nu)
        k1_nu = true_body_acceleration(model, a, r, nu, tau_b, row6(tau_d, 0), row6(cur, 0),
                                       with_current)
        store6(eta_dot, b, k1_eta)
        store6(theta, b, lumped(nominal, a, r, nu, tau_b, k1_nu))
        if advance and alive[b]:
            eta_n, nu_n = rk4(model, eta, nu, tau_b, h, substeps, tau_d, cur, with_current,
                              True, k1_eta, k1_nu)
            store6(x_next, b, eta_n)
            store6(x_next, b, nu_n, 6)
    return eta_dot, theta, x_next


class Plant:
    """True vehicle dynamics with the paper's disturbance and an optional current."""

    def __init__(self, vehicle, disturbance_scale=1.0, current=None):
        self.vehicle = vehicle
        self.disturbance_scale = disturbance_scale
        self.current = current if current is not None else OceanCurrent()

    @classmethod
    def from_settings(cls, settings):
        return cls(Vehicle.true_plant(settings), settings['disturbance.paper_scale'],
                   OceanCurrent.from_settings(settings))

    # --- the time-only inputs, as kernel tables -------------------------------------------------
    def disturbance_table(self, times):
        """(tau_d, cur, current active) at the given times: rows of paper_disturbance and of
        [v_c, v_c_dot] (NED; zeros without a current)."""
        times = np.asarray(times, dtype=np.float64).reshape(-1)
        tau_d = np.ascontiguousarray(paper_disturbance(times, self.disturbance_scale),
                                     dtype=np.float64).reshape(-1, 6)
        active = self.current.active
        cur = np.zeros((times.shape[0], 6))
        if active:
            for i, t in enumerate(times):
                v, v_dot = self.current.velocity_ned(t)
                cur[i, :3], cur[i, 3:] = v, v_dot
        return tau_d, cur, active

    def disturbance_tables(self, times0, dt, substeps=1):
        """:meth:`disturbance_table` at the :meth:`stage_times` of every tick starting at
        ``times0`` (T,): arrays (T, 4 substeps, 6) and the current's activity."""
        times0 = np.asarray(times0, dtype=np.float64)
        h = dt / substeps
        stages = []
        for i in range(substeps):                  # the same arithmetic as stage_times
            ti = times0 + i * h
            stages += [ti, ti + h / 2, ti + h / 2, ti + h]
        times = np.stack(stages, -1)
        tau_d, cur, active = self.disturbance_table(times.reshape(-1))
        shape = times.shape + (6,)
        return tau_d.reshape(shape), cur.reshape(shape), active

    def _at(self, t):
        """tau_d(t) (..., 6) and [v_c, v_c_dot](t) (6,) for one time (or tau_d for times)."""
        tau_d = paper_disturbance(t, self.disturbance_scale)
        active = self.current.active
        cur = np.zeros(6)
        if active:
            v, v_dot = self.current.velocity_ned(t)
            cur[:3], cur[3:] = v, v_dot
        return tau_d, cur, active

    def body_acceleration(self, t, eta, nu, tau):
        """nu_dot of the true plant, eq. (4) with the current acting through nu_r."""
        tau_d, cur, active = self._at(t)
        (eta, nu, tau, tau_d, cur), batch = as_batch(eta, nu, tau, tau_d, cur)
        return _body_acceleration_batch(self.vehicle.model, eta, nu, tau, tau_d, cur,
                                        active).reshape(batch + (6,))

    def derivative(self, t, x, tau):
        tau_d, cur, active = self._at(t)
        (x, tau, tau_d, cur), batch = as_batch(x, tau, tau_d, cur, n=(12, 6, 6, 6))
        return _derivative_batch(self.vehicle.model, x, tau, tau_d, cur, active).reshape(
            batch + (12,))

    @staticmethod
    def stage_times(t, dt, substeps=1):
        """The RK4 stage times of :meth:`step`: t_i, t_i + h/2 (twice), t_i + h per step."""
        h = dt / substeps
        out = []
        for i in range(substeps):
            ti = t + i * h
            out += [ti, ti + h / 2, ti + h / 2, ti + h]
        return out

    def step(self, t, x, tau, dt, substeps=1):
        """Classical RK4 over [t, t + dt] in ``substeps`` steps, tau held."""
        if (not self.current.active and type(x) is np.ndarray and x.shape == (12,)
                and type(tau) is np.ndarray and tau.shape == (6,)):
            return rk4_one(self.vehicle.model,                                    # one call
                           x if x.dtype is _FLOAT64 else x.astype(np.float64),
                           tau if tau.dtype is _FLOAT64 else tau.astype(np.float64),
                           float(t), float(dt), int(substeps), float(self.disturbance_scale))
        (x_b, tau_b), batch = as_batch(x, tau, n=(12, 6))
        table = self.disturbance_table(self.stage_times(t, dt, substeps))
        return self.step_batch(x_b, tau_b, dt, substeps, table).reshape(batch + (12,))

    def step_batch(self, x, tau, dt, substeps, table):
        """:meth:`step` for (B, 12) / (B, 6) float64 arrays, with the stage table given."""
        tau_d, cur, active = table
        return rk4_batch(self.vehicle.model, x, tau, float(dt / substeps), int(substeps), tau_d,
                         cur, active)

    def record_and_step_batch(self, x, tau, nominal, alive, advance, dt, substeps, table):
        """The simulator's tick of the plant (see :func:`record_and_step_batch`): (eta_dot,
        Theta, next x) for (B, 12) / (B, 6) float64 arrays, the stage table given."""
        tau_d, cur, active = table
        return record_and_step_batch(self.vehicle.model, nominal.model, x, tau, alive,
                                     bool(advance), float(dt / substeps), int(substeps),
                                     tau_d, cur, active)

    def earth_acceleration(self, t, x, tau):
        """eta_ddot = J_dot nu + J nu_dot of the true plant."""
        tau_d, cur, active = self._at(t)
        (x, tau, tau_d, cur), batch = as_batch(x, tau, tau_d, cur, n=(12, 6, 6, 6))
        return earth_acceleration_batch(self.vehicle.model, x, tau, tau_d, cur,
                                        active).reshape(batch + (6,))

    def lumped_disturbance(self, t, x, tau, nominal):
        """Theta = eta_ddot - f0 (paper eq. 14): what the observer should estimate."""
        tau_d, cur, active = self._at(t)
        (x, tau, tau_d, cur), batch = as_batch(x, tau, tau_d, cur, n=(12, 6, 6, 6))
        return lumped_disturbance_batch(self.vehicle.model, nominal.model, x, tau, tau_d, cur,
                                        active).reshape(batch + (6,))
