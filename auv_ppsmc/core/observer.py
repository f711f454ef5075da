"""AFTSMDO: the adaptive finite-time sliding-mode disturbance observer (paper eqs. 21-26).

Per axis (all quantities are ``(..., 6)`` arrays, earth frame, acceleration units):

* auxiliary system (eq. 22): ``eta2_hat' = f0 + Theta_hat + mu1``, ``s1 = eta_dot - eta2_hat``
  (eq. 21), ``mu1 = lambda1 sgn(s1)``, ``lambda1 = f + |Theta_hat| + iota``;
* adaptive nesting (eq. 24): ``f' = -(varpi0 + varpi) sgn(rho)``,
  ``varpi' = l0 |rho|`` while ``|rho| > rho0``, ``rho = f - |phi_eq| / l1 - l2``,
  ``phi_eq' = (mu1 - phi_eq) / epsilon``;
* estimate (eq. 26): ``Theta_hat = Upsilon + lambda2 eta_dot``,
  ``Upsilon' = -lambda2 (f0 + Theta_hat) + mu2``, ``mu2 = (delta_hat + lambda3) sgn(mu1)``,
  ``delta_hat' = -k1 delta_hat + |mu1|``;

where ``f0 = M_b^-1 (tau_eta - C_b eta_dot - H_b eta_dot - G_b)`` is the nominal model's
acceleration, so that ``Theta = eta_ddot - f0`` is the lumped disturbance. ``sgn`` is the
boundary-layer function ``x / (|x| + b)`` of Remark 3.

Discretisation (our design, see the README): explicit Euler of these equations at 10 ms
diverges. Each control tick is split into ``substeps``; in each sub-step

* ``s1`` is advanced linearly implicitly (``mu1`` uses the end-of-step ``s1``), which makes the
  stiff loop ``s1' = -lambda1 s1 / (|s1| + b)`` stable for any step;
* ``f`` takes the exact Filippov step of ``f' = -k sgn(rho)`` towards its switching surface
  (it moves by at most ``k h`` and never crosses ``rho = 0``), so a huge ``varpi`` cannot make it
  oscillate;
* ``phi_eq`` and ``delta_hat`` use the exact solution of their linear ODEs over the sub-step;
* ``Upsilon`` is explicit (its loop gain is checked by core.stability).

The measured ``eta_dot`` and ``f0`` are interpolated linearly across the tick. Every equation
acts per axis, so the kernel below loops over (sample, axis) and then over the sub-steps.
"""

from dataclasses import dataclass, fields

import math

import numpy as np

from auv_ppsmc.core._jit import as_batch, njit, rows
from auv_ppsmc.core._settings import from_group
from auv_ppsmc.core.frames import (angle_terms, earth_rates_of, jacobian_inv_times, rotation,
                                   row6, store6)
from auv_ppsmc.core.vehicle import M, mat6_vec, nominal_earth_acceleration


@njit
def sgn(x, b):
    """sgn(x) ~ x / (|x| + b), the boundary-layer replacement of Remark 3 (one value)."""
    return x / (np.abs(x) + b)


@dataclass(frozen=True)
class ObserverGains:
    """Table 2's observer parameters (config 'observer.*')."""

    iota: float = 1.0
    lambda2: float = 1.0
    lambda3: float = 2.0
    varpi0: float = 0.5
    rho0: float = 0.01
    l0: float = 1e4
    l1: float = 0.9
    l2: float = 0.1
    epsilon: float = 0.01
    k1: float = 0.5
    boundary_layer: float = 0.01
    substeps: int = 10

    @classmethod
    def from_settings(cls, settings):
        return from_group(cls, settings, 'observer')


@dataclass
class ObserverState:
    """Continuous states of the observer, each (..., 6)."""

    eta2_hat: np.ndarray
    upsilon: np.ndarray
    f: np.ndarray
    varpi: np.ndarray
    phi_eq: np.ndarray
    delta_hat: np.ndarray
    s1: np.ndarray
    mu1: np.ndarray

    def copy(self):
        return ObserverState(**{f.name: getattr(self, f.name).copy() for f in fields(self)})

    def as_vector(self):
        """All states stacked (..., 8 * 6), order as the fields; for logging/publishing."""
        return np.concatenate([getattr(self, f.name) for f in fields(self)], -1)

    @staticmethod
    def labels():
        return [f.name for f in fields(ObserverState)]


# Rows of the packed state (8, B, 6) handed to the kernel, in the order of ObserverState.
_FIELDS = tuple(f.name for f in fields(ObserverState))
ETA2_HAT, UPSILON, F, VARPI, PHI_EQ, DELTA_HAT, S1, MU1, THETA_HAT = range(9)
#: Rows of the kernel's gain vector (:meth:`Aftsmdo._gain_vector`): the ObserverGains of the
#: same names (epsilon and k1 enter through the exact decays the caller computes).
GAIN = rows('ObserverGainRow', 'iota lambda2 lambda3 varpi0 rho0 l0 l1 l2 epsilon k1 '
            'boundary_layer')


@njit
def observer_step_batch(state, eta_dot_prev, eta_dot, f0_start, f0_end, n, h, gains,
                        decay_phi, decay_delta):
    """One tick of the AFTSMDO for a batch: ``state`` rows 0-7 (., B, 6) as ObserverState, the
    measurements (B, 6); returns (9, B, 6): the new state, then Theta_hat at the end of the tick
    (eq. 26). ``gains``: rows GAIN."""
    iota, lambda2, lambda3 = gains[GAIN.iota], gains[GAIN.lambda2], gains[GAIN.lambda3]
    varpi0, rho0, l0 = gains[GAIN.varpi0], gains[GAIN.rho0], gains[GAIN.l0]
    l1, l2, k1, b = gains[GAIN.l1], gains[GAIN.l2], gains[GAIN.k1], gains[GAIN.boundary_layer]
    out = np.empty((9,) + eta_dot.shape)
    for j in range(eta_dot.shape[0]):
        for ax in range(eta_dot.shape[1]):
            eta2_hat, upsilon = state[ETA2_HAT, j, ax], state[UPSILON, j, ax]
            f, varpi = state[F, j, ax], state[VARPI, j, ax]
            phi_eq, delta_hat = state[PHI_EQ, j, ax], state[DELTA_HAT, j, ax]
            s1, mu1 = state[S1, j, ax], state[MU1, j, ax]
            prev = eta_dot_prev[j, ax]
            d_eta_dot = (eta_dot[j, ax] - prev) / n
            d_f0 = (f0_end[j, ax] - f0_start[j, ax]) / n
            for i in range(n):
                v0 = prev + i * d_eta_dot                       # eta_dot at sub-step start
                v1 = v0 + d_eta_dot                             # ... and end
                f0 = f0_start[j, ax] + (i + 0.5) * d_f0
                theta_hat = upsilon + lambda2 * v0              # eq. (26)
                lam1 = f + np.abs(theta_hat) + iota             # lambda1 of eq. (22)
                # eq. (22)-(23), linearly implicit in s1: s1+ = s1_pred - h lam1 s1+ / (|s1| + b)
                s1_pred = v1 - eta2_hat - h * (f0 + theta_hat)
                gain = lam1 / (np.abs(s1) + b)
                s1_new = s1_pred / (1.0 + h * gain)
                mu1 = gain * s1_new
                eta2_hat = v1 - s1_new
                # eq. (24): phi_eq exact, f exact Filippov step, varpi with the dead zone rho0
                phi_eq = mu1 + (phi_eq - mu1) * decay_phi
                rho = f - np.abs(phi_eq) / l1 - l2
                step_f = np.minimum((varpi0 + varpi) * h, np.abs(rho))
                f = f - np.sign(rho) * step_f
                if np.abs(rho) > rho0:
                    varpi = varpi + h * l0 * np.abs(rho)
                # eq. (26): mu2, Upsilon (explicit), delta_hat exact
                mu2 = (delta_hat + lambda3) * sgn(mu1, b)
                upsilon = upsilon + h * (-lambda2 * (f0 + theta_hat) + mu2)
                a = np.abs(mu1) / k1
                delta_hat = a + (delta_hat - a) * decay_delta
                s1 = s1_new
            out[ETA2_HAT, j, ax], out[UPSILON, j, ax] = eta2_hat, upsilon
            out[F, j, ax], out[VARPI, j, ax] = f, varpi
            out[PHI_EQ, j, ax], out[DELTA_HAT, j, ax] = phi_eq, delta_hat
            out[S1, j, ax], out[MU1, j, ax] = s1, mu1
            out[THETA_HAT, j, ax] = upsilon + lambda2 * eta_dot[j, ax]     # eq. (26)
    return out


#: Rows of the packed input of :meth:`Aftsmdo.step_measured` (a (5, 6) array): the previous
#: tick's measured pose and velocity, this tick's, and the wrench applied in between.
MEASURED = rows('ObserverMeasuredRow', 'eta0 nu0 eta nu tau')
#: The same with a sixth row, this tick's eta_dot as given (the state estimator's), which the
#: kernel then takes instead of computing J(eta) nu ((6, 6) array).
ESTIMATED = rows('ObserverEstimatedRow', 'eta0 nu0 eta nu tau eta_dot')


@njit
def observer_step_measured(x, model, state, eta_dot_prev, n, h, gains, decay_phi, decay_delta,
                           eta_dot, force):
    """:func:`observer_step_batch` for one sample from the measured states ``x`` (rows
    :data:`MEASURED`), with the observer node's per-tick steps in the same call: eta_dot =
    J(eta) nu (eq. 1), f0 at both ends of the tick under the same wrench (eq. 22), and
    Theta_hat as the body force M J^-1 Theta_hat. With a sixth row (:data:`ESTIMATED`) eta_dot
    is that row. Writes ``eta_dot`` and ``force`` (1, 6); returns (the kernel's (9, 1, 6),
    whether it and the force are finite)."""
    a0, a = angle_terms(row6(x, MEASURED.eta0)), angle_terms(row6(x, MEASURED.eta))
    r = rotation(a)
    nu, tau = row6(x, MEASURED.nu), row6(x, MEASURED.tau)
    if x.shape[0] > ESTIMATED.eta_dot:
        store6(eta_dot, 0, row6(x, ESTIMATED.eta_dot))
    else:
        store6(eta_dot, 0, earth_rates_of(a, r, nu))                         # eq. (1)
    f0_start, f0_end = np.empty((1, 6)), np.empty((1, 6))
    store6(f0_start, 0, nominal_earth_acceleration(model, a0, rotation(a0),
                                                   row6(x, MEASURED.nu0), tau))
    store6(f0_end, 0, nominal_earth_acceleration(model, a, r, nu, tau))
    out = observer_step_batch(state, eta_dot_prev, eta_dot, f0_start, f0_end, n, h, gains,
                              decay_phi, decay_delta)
    store6(force, 0, mat6_vec(model, M, jacobian_inv_times(a, r, row6(out[THETA_HAT], 0))))
    finite = True
    for i in range(6):
        finite = finite and np.isfinite(force[0, i])
        for k in range(9):
            finite = finite and np.isfinite(out[k, 0, i])
    return out, finite


class Aftsmdo:
    """The observer; ``reset`` then ``step`` once per control tick."""

    def __init__(self, gains):
        self.gains = gains
        self.state = None
        self._eta_dot = None
        self._f0 = None
        self._packed = None          # (last result (9, B, 6), the views it was split into)
        self._gains_cache = (None, None)
        self._steps_cache = (None, None)

    def reset(self, eta_dot0):
        """Initial conditions of Table 2: f, varpi, phi_eq, delta_hat, Theta_hat all zero."""
        eta_dot0 = np.asarray(eta_dot0, float)
        z = np.zeros_like(eta_dot0)
        self.state = ObserverState(eta2_hat=eta_dot0.copy(),
                                   upsilon=-self.gains.lambda2 * eta_dot0,
                                   f=z.copy(), varpi=z.copy(), phi_eq=z.copy(),
                                   delta_hat=z.copy(), s1=z.copy(), mu1=z.copy())
        self._eta_dot = eta_dot0.copy()
        self._packed = None

    def estimate(self, eta_dot=None):
        """Theta_hat = Upsilon + lambda2 eta_dot (eq. 26)."""
        eta_dot = self._eta_dot if eta_dot is None else eta_dot
        return self.state.upsilon + self.gains.lambda2 * eta_dot

    def _gain_vector(self):
        g = self.gains
        if self._gains_cache[0] is not g:
            vec = np.array([getattr(g, k) for k in GAIN._fields], dtype=np.float64)
            self._gains_cache = (g, vec)
        return self._gains_cache[1]

    def _sub_steps(self, dt):
        """(n, h, exp(-h / epsilon), exp(-k1 h)) for a tick of length dt."""
        g = self.gains
        key = (dt, g.substeps, g.epsilon, g.k1)
        if self._steps_cache[0] != key:
            n = int(g.substeps)
            h = dt / n
            self._steps_cache = (key, (n, float(h), math.exp(-h / g.epsilon),
                                       math.exp(-g.k1 * h)))
        return self._steps_cache[1]

    def _packed_state(self, batch, n_rows):
        """The state as one (8, B, 6) array (or the last result, whose rows 0-7 are the state,
        when the fields are still the views of it that step set: nobody replaced them)."""
        st = self.state
        if self._packed is not None:
            packed, views = self._packed
            if packed.shape[1] == n_rows and st.eta2_hat is views[0] and \
                    st.upsilon is views[1] and st.f is views[2] and st.varpi is views[3] and \
                    st.phi_eq is views[4] and st.delta_hat is views[5] and st.s1 is views[6] \
                    and st.mu1 is views[7]:
                return packed
        return np.stack([np.broadcast_to(np.asarray(getattr(st, name), np.float64),
                                         batch + (6,)).reshape(n_rows, 6)
                         for name in _FIELDS])

    def _advance(self, dt, eta_dot, eta_dot_prev, f0_start, f0_end, batch):
        """Run the kernel on (B, 6) arrays, rebind the state fields; returns (9, B, 6)."""
        n, h, decay_phi, decay_delta = self._sub_steps(dt)
        packed = observer_step_batch(self._packed_state(batch, eta_dot.shape[0]), eta_dot_prev,
                                     eta_dot, f0_start, f0_end, n, h, self._gain_vector(),
                                     decay_phi, decay_delta)
        views = tuple(packed.reshape((9,) + batch + (6,)))
        st = self.state
        (st.eta2_hat, st.upsilon, st.f, st.varpi, st.phi_eq, st.delta_hat, st.s1,
         st.mu1) = views[:8]
        self._packed = (packed, views)
        return views[THETA_HAT]

    def step(self, dt, eta_dot, f0_start, f0_end=None):
        """Advance over one tick of length ``dt`` to the measurement ``eta_dot``.

        ``f0_start``/``f0_end`` are f0 at the start and end of the tick (same applied wrench);
        returns Theta_hat at the end of the tick.
        """
        f0_end = f0_start if f0_end is None else f0_end
        (eta_dot_b, prev, f0_s, f0_e, _), batch = as_batch(eta_dot, self._eta_dot, f0_start,
                                                           f0_end, self.state.upsilon)
        theta_hat = self._advance(dt, eta_dot_b, prev, f0_s, f0_e, batch)
        self._eta_dot = np.array(eta_dot, dtype=float)
        return theta_hat

    def step_measured(self, dt, x, model):
        """:meth:`step` from the measured states packed in ``x`` ((5, 6) float64, rows
        :data:`MEASURED`; or (6, 6), rows :data:`ESTIMATED`: eta_dot given) of one sample,
        eta_dot and f0 computed in the same kernel call (``model``: the nominal vehicle's
        table): (Theta_hat (6,), Theta_hat as the body force M J^-1 Theta_hat (6,), this tick's
        eta_dot (6,), whether all of it is finite)."""
        n, h, decay_phi, decay_delta = self._sub_steps(dt)
        eta_dot, force = np.empty((1, 6)), np.empty((1, 6))
        packed, finite = observer_step_measured(
            x, model, self._packed_state((), 1), self._eta_dot.reshape(1, 6), n, h,
            self._gain_vector(), decay_phi, decay_delta, eta_dot, force)
        views = tuple(packed.reshape(9, 6))
        st = self.state
        (st.eta2_hat, st.upsilon, st.f, st.varpi, st.phi_eq, st.delta_hat, st.s1,
         st.mu1) = views[:8]
        self._packed = (packed, views)
        self._eta_dot = eta_dot[0]
        return views[THETA_HAT], force[0], eta_dot[0], finite

    def step_batch(self, dt, eta_dot, f0_start, f0_end):
        """:meth:`step` for float64 C-contiguous (B, 6) arrays of the state's own batch (the
        simulator's path, after ``reset`` with a (B, 6) array); returns Theta_hat (B, 6)."""
        theta_hat = self._advance(dt, eta_dot, self._eta_dot, f0_start, f0_end,
                                  (eta_dot.shape[0],))
        self._eta_dot = eta_dot.copy()
        return theta_hat
