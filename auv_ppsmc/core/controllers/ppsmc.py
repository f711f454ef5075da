"""PP-SMC: the prescribed-performance sliding-mode controller (paper section 3.2, eqs. 47-61).

Per axis: the error transformation zeta = phi(t) e (eq. 47) with phi of Definition 1 (eq. 19),
the performance functions l_a, l_b of Definition 2 (eq. 20), barrier gains h_a = 1/F_a,
h_b = 1/F_b with F_a = l_a^2 - zeta^2, F_b = l_b^2 - zeta_dot^2, the surface
S1 = h_a K1 e + h_b e_dot (eq. 50) and the law (61), with the derivatives h_a', Lambda, P1
re-derived from the definitions (docs/equations.md section 5: the print drops two signs), so
that S1' = Lambda e_ddot + P1 exactly (finite differences in test/core/test_ppsmc.py).

Not in the paper (docs/controller.md): the Lambda guard (``lambda_min``), the guarded barrier
(``barrier_margin``: h continues along its tangent below F = m l^2, finite for any error) and
the restart of an axis's transient when its error leaves a funnel (``restart_on_violation``).

In: gains (:class:`PpsmcGains`, from the ``ppsmc.*`` settings), the nominal vehicle. Out:
:meth:`Ppsmc.step` gives the body wrench tau = J^T tau_eta and ``info`` (the sliding terms,
violations, restarts, time origins). The maths is written once per axis (``*_axis`` kernels);
the public functions and :class:`Ppsmc` run it over batches.
"""

from collections import namedtuple
from dataclasses import dataclass

import numpy as np

from auv_ppsmc.core._jit import as_batch, as_flat, njit, rows, unflat
from auv_ppsmc.core._settings import from_group
from auv_ppsmc.core.frames import (angle_terms, earth_rates_of, rotation, row6, store6,
                                   tracking_errors, tup6)
from auv_ppsmc.core.observer import sgn
from auv_ppsmc.core.vehicle import body_wrench, M_INV, mat6_vec

_MIN_BARRIER = 1e-9
#: Largest |tau_i| (N, N m) the law outputs: a wrench beyond it is scaled down along its own
#: direction. Near a barrier (or its guarded band) eq. (61) can ask for 1e6 N and more, which
#: no thruster gives and which the node graph's input checks refuse; 1e5 is ~70 times what the
#: eight 500 N thrusters can produce, so the allocator saturates either way and, with its
#: direction-keeping 'scale' saturation, applies exactly the same thrusts.
TAU_BOUND = 1e5

#: What the per-axis kernels return, by name: :func:`funnel_axis` a Funnel, :func:`sliding_axis`
#: a Sliding (the funnel quantities, the sliding terms, then F_a, F_b before the floor: > 0
#: inside the funnel).
Funnel = namedtuple('Funnel', 'phi phi_dot phi_ddot l_a l_a_dot l_b l_b_dot zeta zeta_dot')
Sliding = namedtuple('Sliding', Funnel._fields + ('h_a', 'h_b', 's1', 'lam', 'p1', 'f_a', 'f_b'))
#: Keys of the funnel / sliding dictionaries.
FUNNEL_KEYS = Funnel._fields
SLIDING_KEYS = Sliding._fields[:-2]
_TIME_KEYS = FUNNEL_KEYS[:7]            # depend on t and the gains only
#: Rows of the batch kernels' outputs: (len(Funnel._fields), B, 6) and (len(ROW), B, 6).
ROW = rows('SlidingRow', Sliding._fields)
_N_FUNNEL, _N_ROWS = len(Funnel._fields), len(ROW)
#: Rows of the per-axis gain table (:meth:`PpsmcGains.axis_table`) ...
GAIN = rows('PpsmcGainRow', 'k1 k2 k3 t_a t_b t_c vartheta_a vartheta_b sigma_a sigma_b')
#: ... and of the scalar table (:meth:`PpsmcGains.scalar_table`): the barrier floor, then
#: guard = 1.0 for the guarded barrier (barrier_margin > 0), else 0.0.
SCALAR = rows('PpsmcScalarRow', 'floor boundary_layer young_coefficient lambda_min guard')


# --- per-axis kernels -------------------------------------------------------------------------
@njit
def error_transformation_axis(t, t_c):
    """phi, phi', phi'' of Definition 1 (eq. 19) for one axis."""
    if not t < t_c:
        return 1.0, 0.0, 0.0
    tt = np.minimum(np.maximum(t, 0.0), t_c)
    u = t_c - tt
    d = u ** 3 + tt ** 3
    n = 3 * t_c * tt ** 2 * u ** 2
    n_dot = 6 * t_c * tt * u * (t_c - 2 * tt)
    d_dot = 3 * t_c * (2 * tt - t_c)
    return tt ** 3 / d, n / d ** 2, (n_dot * d - 2 * n * d_dot) / d ** 3


@njit
def performance_axis(t, t_m, vartheta, sigma):
    """l, l' of Definition 2 (eq. 20) for one axis."""
    if not t < t_m:
        return sigma, 0.0
    u = t_m - t
    ex = np.exp(1.0 - t_m / u)
    return (vartheta - sigma) * ex + sigma, -(vartheta - sigma) * ex * t_m / u ** 2


@njit
def funnel_axis(t, e, e_dot, t_a, t_b, t_c, vartheta_a, vartheta_b, sigma_a, sigma_b):
    """phi and its rates, l_a, l_a', l_b, l_b', zeta (eq. 47) and zeta_dot (eq. 48)."""
    phi, phi_dot, phi_ddot = error_transformation_axis(t, t_c)
    l_a, l_a_dot = performance_axis(t, t_a, vartheta_a, sigma_a)
    l_b, l_b_dot = performance_axis(t, t_b, vartheta_b, sigma_b)
    zeta = phi * e                                   # eq. (47)
    zeta_dot = phi_dot * e + phi * e_dot             # eq. (48)
    return Funnel(phi, phi_dot, phi_ddot, l_a, l_a_dot, l_b, l_b_dot, zeta, zeta_dot)


@njit
def barrier(f_raw, l_sq, floor, guard):
    """(h, -dh/dF) of the barrier h = 1/F (eq. 51) at F = f_raw: floored at floor l^2
    (guard false: the paper's h with a 1e-9 floor), or continued along its tangent below
    delta = floor l^2 (guard true: the guarded barrier, see the module docstring)."""
    delta = floor * l_sq
    if guard and f_raw < delta:
        return (2.0 * delta - f_raw) / delta ** 2, 1.0 / delta ** 2
    h = 1.0 / np.maximum(f_raw, delta)
    return h, h * h


@njit
def sliding_axis(t, e, e_dot, k1, t_a, t_b, t_c, vartheta_a, vartheta_b, sigma_a, sigma_b,
                 floor, guard=False):
    """The :class:`Sliding` terms: the funnel quantities, then h_a, h_b, S1 (eq. 50), Lambda
    and P1 (eq. 60, corrected reading), and F_a, F_b before the floor (> 0: inside the
    funnel)."""
    phi, phi_dot, phi_ddot, l_a, l_a_dot, l_b, l_b_dot, zeta, zeta_dot = funnel_axis(
        t, e, e_dot, t_a, t_b, t_c, vartheta_a, vartheta_b, sigma_a, sigma_b)
    f_a_raw = l_a ** 2 - zeta ** 2
    f_b_raw = l_b ** 2 - zeta_dot ** 2
    h_a, g_a = barrier(f_a_raw, l_a ** 2, floor, guard)               # eq. (51)
    h_b, g_b = barrier(f_b_raw, l_b ** 2, floor, guard)
    s1 = h_a * k1 * e + h_b * e_dot                                   # eq. (50)
    h_a_dot = g_a * (-2 * l_a * l_a_dot + 2 * zeta * zeta_dot)                 # eq. (56)
    lam = h_b + 2 * g_b * phi * zeta_dot * e_dot                               # eq. (60)
    p1 = (g_b * (-2 * l_b * l_b_dot
                 + 2 * zeta_dot * (phi_ddot * e + 2 * phi_dot * e_dot)) * e_dot
          + h_a * k1 * e_dot + h_a_dot * k1 * e)                               # eq. (60)
    return Sliding(phi, phi_dot, phi_ddot, l_a, l_a_dot, l_b, l_b_dot, zeta, zeta_dot,
                   h_a, h_b, s1, lam, p1, f_a_raw, f_b_raw)


@njit
def funnel_of_table(t, e, e_dot, g, i):
    """:func:`funnel_axis` with axis i's gains read from the gain table ``g`` (rows GAIN)."""
    return funnel_axis(t, e, e_dot, g[GAIN.t_a, i], g[GAIN.t_b, i], g[GAIN.t_c, i],
                       g[GAIN.vartheta_a, i], g[GAIN.vartheta_b, i], g[GAIN.sigma_a, i],
                       g[GAIN.sigma_b, i])


@njit
def sliding_of_table(t, e, e_dot, g, i, floor, guard):
    """:func:`sliding_axis` with axis i's gains read from the gain table ``g`` (rows GAIN)."""
    return sliding_axis(t, e, e_dot, g[GAIN.k1, i], g[GAIN.t_a, i], g[GAIN.t_b, i],
                        g[GAIN.t_c, i], g[GAIN.vartheta_a, i], g[GAIN.vartheta_b, i],
                        g[GAIN.sigma_a, i], g[GAIN.sigma_b, i], floor, guard)


@njit
def command_axis(t, e, e_dot, eta_d_ddot, theta_hat, g, i, floor, boundary_layer,
                 young_coefficient, lambda_min, out, b, guard=False):
    """eq. (61) for axis i of sample b: stores the :class:`Sliding` terms (guarded Lambda) in
    out[:, b, i] (rows ROW); returns the commanded eta_ddot."""
    st = sliding_of_table(t, e, e_dot, g, i, floor, guard)
    for k in range(_N_ROWS):
        out[k, b, i] = st[k]
    lam = np.maximum(st.lam, lambda_min * st.h_b)             # guard, see module doc
    out[ROW.lam, b, i] = lam
    reach = -g[GAIN.k2, i] * st.s1 - g[GAIN.k3, i] * sgn(st.s1, boundary_layer) - st.p1
    return reach / lam + eta_d_ddot - theta_hat - young_coefficient * lam * st.s1


# --- batch kernels ----------------------------------------------------------------------------
@njit
def _error_transformation_flat(t, t_c):
    out = np.empty((3, t.shape[0]))
    for k in range(t.shape[0]):
        out[0, k], out[1, k], out[2, k] = error_transformation_axis(t[k], t_c[k])
    return out


@njit
def _performance_flat(t, t_m, vartheta, sigma):
    out = np.empty((2, t.shape[0]))
    for k in range(t.shape[0]):
        out[0, k], out[1, k] = performance_axis(t[k], t_m[k], vartheta[k], sigma[k])
    return out


@njit
def _funnel_batch(t, e, e_dot, g):
    out = np.empty((_N_FUNNEL,) + e.shape)
    for b in range(e.shape[0]):
        for i in range(e.shape[1]):
            ft = funnel_of_table(t[b, i], e[b, i], e_dot[b, i], g, i)
            for k in range(_N_FUNNEL):
                out[k, b, i] = ft[k]
    return out


@njit
def _sliding_batch(t, e, e_dot, g, floor, guard):
    out = np.empty((_N_ROWS,) + e.shape)
    for b in range(e.shape[0]):
        for i in range(e.shape[1]):
            st = sliding_of_table(t[b, i], e[b, i], e_dot[b, i], g, i, floor, guard)
            for k in range(_N_ROWS):
                out[k, b, i] = st[k]
    return out


@njit
def restarting_command_axis(t, t0, restart, e, e_dot, eta_d_ddot, theta_hat, g, i, scalars,
                            out, b, restarts, violation):
    """command_axis at the axis's local time t - t0[b, i]; when the given error is outside
    the funnel or in the guarded band (F < floor l^2) the violation is flagged and, with
    ``restart``, the axis's origin moves to t and the command is recomputed there."""
    floor, boundary_layer = scalars[SCALAR.floor], scalars[SCALAR.boundary_layer]
    young, lambda_min = scalars[SCALAR.young_coefficient], scalars[SCALAR.lambda_min]
    guard = scalars[SCALAR.guard] > 0.0
    accel = command_axis(t - t0[b, i], e, e_dot, eta_d_ddot, theta_hat, g, i, floor,
                         boundary_layer, young, lambda_min, out, b, guard)
    f_a, f_b = out[ROW.f_a, b, i], out[ROW.f_b, b, i]
    bad = ((not f_a >= floor * out[ROW.l_a, b, i] ** 2)
           or (not f_b >= floor * out[ROW.l_b, b, i] ** 2))
    violation[b, i] = bad
    if bad and restart:
        t0[b, i] = t
        restarts[b, i] += 1
        accel = command_axis(0.0, e, e_dot, eta_d_ddot, theta_hat, g, i, floor,
                             boundary_layer, young, lambda_min, out, b, guard)
    return accel


@njit
def ppsmc_step_batch(t, t0, restart, eta, nu, eta_d, eta_d_dot, eta_d_ddot, theta_hat, g,
                     scalars, model, restarts, violation):
    """Ppsmc.step for a (B, 6) batch: (tau, sliding terms (ROW, B, 6)). ``t0`` (B, 6) are the
    axes' time origins, ``restarts`` (B, 6) their restart counts and ``violation`` (B, 6) the
    funnel violations of this tick (all updated in place)."""
    out = np.empty((_N_ROWS,) + eta.shape)
    tau = np.empty(eta.shape)
    accel = np.empty(6)
    for b in range(eta.shape[0]):
        nu_b = row6(nu, b)
        e, e_dot, a, r = tracking_errors(row6(eta, b), nu_b, row6(eta_d, b), row6(eta_d_dot, b))
        for i in range(6):
            accel[i] = restarting_command_axis(t, t0, restart, e[i], e_dot[i],
                                               eta_d_ddot[b, i], theta_hat[b, i], g, i,
                                               scalars, out, b, restarts, violation)
        store6(tau, b, body_wrench(model, a, r, nu_b, tup6(accel)))    # tau = J^T tau_eta
        peak = 0.0
        for i in range(6):
            peak = max(peak, abs(tau[b, i]))
        if peak > TAU_BOUND:                                           # see TAU_BOUND
            for i in range(6):
                tau[b, i] *= TAU_BOUND / peak
    return tau, out


#: Rows of the packed one-sample input of :meth:`Ppsmc.step_packed` (a (6, 6) array): the pose,
#: the body velocity, the reference and its two rates, the disturbance estimate as a body force.
PACKED = rows('PpsmcPackedRow', 'eta nu eta_d eta_d_dot eta_d_ddot force')
#: Bits of :func:`ppsmc_step_packed`'s return code.
NONFINITE, VIOLATED = 1, 2


@njit
def ppsmc_step_packed(t, h, t0_scalar, uniform, t0, restart, x, use_force, g, scalars, model,
                      restarts, violation, out, tau):
    """:func:`ppsmc_step_batch` for one sample packed in ``x`` (rows :data:`PACKED`), with the
    node's per-tick steps in the same call: the reference carried ``h`` s ahead by its own rates
    (eta_d + eta_d_dot h + eta_d_ddot h^2 / 2, as the controller node's ``_reference_at``), the
    estimate theta_hat = J M^-1 f of the body force (as
    ``Vehicle.earth_acceleration_from_body_force``; zero without ``use_force``), and the time
    origins ``t0`` (1, 6) filled from ``t0_scalar`` when ``uniform``. Writes ``tau`` (1, 6) and
    the sliding terms ``out`` (ROW, 1, 6); returns NONFINITE | VIOLATED bits."""
    if uniform:
        for i in range(6):
            t0[0, i] = t0_scalar
    eta, nu = row6(x, PACKED.eta), row6(x, PACKED.nu)
    eta_d, eta_d_dot = row6(x, PACKED.eta_d), row6(x, PACKED.eta_d_dot)
    eta_d_ddot = row6(x, PACKED.eta_d_ddot)
    if h != 0.0:
        eta_d = (eta_d[0] + h * eta_d_dot[0] + 0.5 * h * h * eta_d_ddot[0],
                 eta_d[1] + h * eta_d_dot[1] + 0.5 * h * h * eta_d_ddot[1],
                 eta_d[2] + h * eta_d_dot[2] + 0.5 * h * h * eta_d_ddot[2],
                 eta_d[3] + h * eta_d_dot[3] + 0.5 * h * h * eta_d_ddot[3],
                 eta_d[4] + h * eta_d_dot[4] + 0.5 * h * h * eta_d_ddot[4],
                 eta_d[5] + h * eta_d_dot[5] + 0.5 * h * h * eta_d_ddot[5])
        eta_d_dot = (eta_d_dot[0] + h * eta_d_ddot[0], eta_d_dot[1] + h * eta_d_ddot[1],
                     eta_d_dot[2] + h * eta_d_ddot[2], eta_d_dot[3] + h * eta_d_ddot[3],
                     eta_d_dot[4] + h * eta_d_ddot[4], eta_d_dot[5] + h * eta_d_ddot[5])
    if use_force:
        a = angle_terms(eta)
        theta_hat = earth_rates_of(a, rotation(a), mat6_vec(model, M_INV, row6(x, PACKED.force)))
    else:
        theta_hat = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    e, e_dot, a, r = tracking_errors(eta, nu, eta_d, eta_d_dot)
    accel = np.empty(6)
    for i in range(6):
        accel[i] = restarting_command_axis(t, t0, restart, e[i], e_dot[i], eta_d_ddot[i],
                                           theta_hat[i], g, i, scalars, out, 0, restarts,
                                           violation)
    store6(tau, 0, body_wrench(model, a, r, nu, tup6(accel)))        # tau = J^T tau_eta
    peak = 0.0
    for i in range(6):
        peak = max(peak, abs(tau[0, i]))
    if peak > TAU_BOUND:                                               # see TAU_BOUND
        for i in range(6):
            tau[0, i] *= TAU_BOUND / peak
    code = 0
    for i in range(6):
        if not np.isfinite(tau[0, i]):
            code |= NONFINITE
        if violation[0, i]:
            code |= VIOLATED
    return code


# --- public functions -------------------------------------------------------------------------
def error_transformation(t, t_c):
    """phi(t), phi'(t), phi''(t) of Definition 1 (eq. 19): t^3 / ((T_c - t)^3 + t^3), 1 after."""
    (t, t_c), shape = as_flat(t, t_c)
    out = _error_transformation_flat(t, t_c)
    return tuple(unflat(out[k], shape) for k in range(3))


def performance_function(t, t_m, vartheta, sigma):
    """l(t), l'(t) of Definition 2 (eq. 20): (vartheta - sigma) exp(1 - T/(T - t)) + sigma."""
    (t, t_m, vartheta, sigma), shape = as_flat(t, t_m, vartheta, sigma)
    out = _performance_flat(t, t_m, vartheta, sigma)
    return unflat(out[0], shape), unflat(out[1], shape)


@dataclass(frozen=True)
class PpsmcGains:
    """Table 2's controller parameters (config 'ppsmc.*'), per-axis arrays."""

    k1: np.ndarray
    k2: np.ndarray
    k3: np.ndarray
    t_a: np.ndarray
    t_b: np.ndarray
    t_c: np.ndarray
    vartheta_a: np.ndarray
    vartheta_b: np.ndarray
    sigma_a: np.ndarray
    sigma_b: np.ndarray
    boundary_layer: float
    young_coefficient: float
    lambda_min: float
    barrier_margin: float

    restart_on_violation: bool = False

    @classmethod
    def from_settings(cls, settings):
        return from_group(cls, settings, 'ppsmc')

    def axis_table(self, width=6):
        """The per-axis gains as one (len(GAIN), width) array, rows GAIN (the kernels')."""
        return np.stack([np.broadcast_to(np.asarray(getattr(self, k), np.float64), (width,))
                         for k in GAIN._fields])

    def scalar_table(self):
        """The scalar gains as one array, rows SCALAR (the kernels')."""
        return np.array(type(SCALAR)(
            floor=max(self.barrier_margin, _MIN_BARRIER), boundary_layer=self.boundary_layer,
            young_coefficient=self.young_coefficient, lambda_min=self.lambda_min,
            guard=1.0 if self.barrier_margin > 0 else 0.0), dtype=np.float64)


def _time_terms(t, gains):
    """The funnel quantities that depend on t and the gains only, at their own shape."""
    phi, phi_dot, phi_ddot = error_transformation(t, gains.t_c)
    l_a, l_a_dot = performance_function(t, gains.t_a, gains.vartheta_a, gains.sigma_a)
    l_b, l_b_dot = performance_function(t, gains.t_b, gains.vartheta_b, gains.sigma_b)
    return dict(phi=phi, phi_dot=phi_dot, phi_ddot=phi_ddot, l_a=l_a, l_a_dot=l_a_dot,
                l_b=l_b, l_b_dot=l_b_dot)


def _as_terms(out, keys, shape, t, gains):
    """Kernel output rows as a dict of arrays of ``shape``; the t-only keys keep the shape
    broadcast(t, gains), as numpy broadcasting gives them."""
    terms = {k: out[n].reshape(shape) for n, k in enumerate(keys)}
    t_shape = np.broadcast_shapes(np.shape(t), np.shape(gains.t_c), np.shape(gains.t_a),
                                  np.shape(gains.t_b))
    if t_shape != shape:
        terms.update(_time_terms(t, gains))
    return terms


def _broadcast_axes(t, e, e_dot, gains):
    """t, e, e_dot broadcast to one shape (..., C) as (B, C) arrays, the gain table, and
    that shape (C = the number of axes, 6)."""
    shape = np.broadcast_shapes(np.shape(t), np.shape(e), np.shape(e_dot),
                                *(np.shape(getattr(gains, k)) for k in GAIN._fields))
    full = shape if shape else (1,)
    (t, e, e_dot), _ = as_batch(np.broadcast_to(np.asarray(t, np.float64), full), e, e_dot,
                                n=full[-1])
    return t, e, e_dot, gains.axis_table(full[-1]), shape


def funnel_terms(t, e, e_dot, gains):
    """zeta, zeta_dot (eqs. 47-48), l_a, l_b and their rates, phi and its rates."""
    t_b, e_b, e_dot_b, g, shape = _broadcast_axes(t, e, e_dot, gains)
    return _as_terms(_funnel_batch(t_b, e_b, e_dot_b, g), FUNNEL_KEYS, shape, t, gains)


def sliding_terms(t, e, e_dot, gains):
    """S1 (eq. 50), Lambda and P1 (eq. 60, corrected reading) and the funnel quantities."""
    t_b, e_b, e_dot_b, g, shape = _broadcast_axes(t, e, e_dot, gains)
    floor = max(gains.barrier_margin, _MIN_BARRIER)
    out = _sliding_batch(t_b, e_b, e_dot_b, g, floor, gains.barrier_margin > 0)
    st = _as_terms(out, SLIDING_KEYS, shape, t, gains)
    st.update(inside_a=out[ROW.f_a].reshape(shape) > 0, inside_b=out[ROW.f_b].reshape(shape) > 0)
    return st


class Ppsmc:
    """The paper's controller; ``step`` returns the body wrench and the sliding variables."""

    name = 'ppsmc'
    uses_estimate = True

    def __init__(self, gains, vehicle):
        self.gains = gains
        self.vehicle = vehicle
        self.t0 = 0.0                    # time origin: a scalar, or (B, 6) once axes restart
        self.restarts = None             # (B, 6) restart counts (allocated at the first step)
        self._t0_array = (None, None)    # (scalar origin, batch size) -> its (B, 6) array
        self._tables = (None, None, None, None)
        self._packed = None              # step_packed's work arrays
        self._packed_step = None         # (t, t0) of the last step_packed

    def reset(self, t0=0.0):
        """Restart the error transformation (and so the funnels) of every axis from time
        origin t0 (restart counts are kept)."""
        self.t0 = float(t0)

    def _origins(self, nb):
        """(t0, restarts) as (B, 6) arrays for a batch of nb (the stored ones if they fit; a
        scalar origin's array is made once per origin and batch size)."""
        t0 = self.t0
        if not (isinstance(t0, np.ndarray) and t0.shape == (nb, 6)):
            key = (float(t0), nb)
            if self._t0_array[0] != key:
                self._t0_array = (key, np.full((nb, 6), key[0]))
            t0 = self._t0_array[1].copy()
        if self.restarts is None or self.restarts.shape != (nb, 6):
            self.restarts = np.zeros((nb, 6), np.int64)
        return t0, self.restarts

    def _gain_tables(self):
        g = self.gains
        if self._tables[0] is not g:
            t_shape = np.broadcast_shapes(*(np.shape(getattr(g, k)) for k in (
                't_c', 't_a', 't_b', 'vartheta_a', 'vartheta_b', 'sigma_a', 'sigma_b')))
            self._tables = (g, g.axis_table(), g.scalar_table(), t_shape)
        return self._tables[1], self._tables[2]

    def _info(self, out, batch, t, uniform=True):
        """The sliding-term dict from the kernel's (ROW, B, 6) output. For a scalar t (one time
        origin for all, ``uniform``) the t-only terms have the gains' shape (numpy
        broadcasting): any row of the batch holds them."""
        shape = batch + (6,)
        n = len(SLIDING_KEYS)
        st = dict(zip(SLIDING_KEYS, out[:n].reshape((n,) + shape)))
        t_shape = self._tables[3]
        if uniform and t_shape != shape:
            if out.shape[1] > 0 and t_shape == (6,):
                st.update(zip(_TIME_KEYS, out[:len(_TIME_KEYS), 0]))
            else:
                st.update(_time_terms(t, self.gains))
        st['inside_a'] = out[ROW.f_a].reshape(shape) > 0
        st['inside_b'] = out[ROW.f_b].reshape(shape) > 0
        return st

    def _keep_origins(self, t0, violation):
        """Store the kernel's time origins if an axis restarted or they already differ per
        axis; returns whether one scalar origin still holds for all (``uniform``)."""
        uniform = not isinstance(self.t0, np.ndarray)
        if self.gains.restart_on_violation and np.any(violation):
            self.t0 = t0                                      # some axis restarted
            uniform = False
        elif not uniform:
            self.t0 = t0
        return uniform

    def _finish(self, out, batch, t, t0, violation, uniform=None):
        if uniform is None:
            uniform = self._keep_origins(t0, violation)
        t_local = float(t - self.t0) if uniform else None     # uniform: t0 still the scalar
        info = self._info(out, batch, t_local, uniform)
        shape = batch + (6,)
        info['violation'] = violation.reshape(shape)
        info['restarts'] = self.restarts.reshape(shape).copy()
        info['t0'] = np.broadcast_to(t0, violation.shape).reshape(shape).copy()
        return info

    def step(self, t, eta, nu, reference, theta_hat):
        eta_d, eta_d_dot, eta_d_ddot = reference
        (eta, nu, eta_d, eta_d_dot, eta_d_ddot, theta_hat), batch = as_batch(
            eta, nu, eta_d, eta_d_dot, eta_d_ddot, theta_hat)
        tau, (out, t0, violation, uniform) = self._step_kernel(
            t, eta, nu, eta_d, eta_d_dot, eta_d_ddot, theta_hat)
        return tau.reshape(batch + (6,)), self._finish(out, batch, t, t0, violation, uniform)

    def _step_kernel(self, t, eta, nu, eta_d, eta_d_dot, eta_d_ddot, theta_hat):
        g, scalars = self._gain_tables()
        t0, restarts = self._origins(eta.shape[0])
        violation = np.zeros(eta.shape, bool)
        tau, out = ppsmc_step_batch(float(t), t0, self.gains.restart_on_violation, eta, nu,
                                    eta_d, eta_d_dot, eta_d_ddot, theta_hat, g, scalars,
                                    self.vehicle.model, restarts, violation)  # tau = J^T tau_eta
        return tau, (out, t0, violation, self._keep_origins(t0, violation))

    def step_packed(self, t, h, x, use_force):
        """:meth:`step` for one sample packed in ``x`` ((6, 6) float64, rows :data:`PACKED`),
        the reference carried ``h`` s ahead and theta_hat from the body force row (with
        ``use_force``), in one kernel call (the controller node's per-tick path): (tau (6,),
        NONFINITE | VIOLATED bits). :meth:`packed_info` gives this step's ``info``."""
        g, scalars = self._gain_tables()
        uniform = not isinstance(self.t0, np.ndarray)
        if self.restarts is None or self.restarts.shape != (1, 6):
            self.restarts = np.zeros((1, 6), np.int64)
        work = self._packed
        if work is None:
            work = self._packed = (np.empty((1, 6)), np.zeros((1, 6), bool),
                                   np.empty((_N_ROWS, 1, 6)), np.empty((1, 6)))
        scratch, violation, out, tau = work
        if uniform:
            t0, t0_scalar = scratch, float(self.t0)
        else:
            if self.t0.shape != (1, 6):
                self.t0 = np.array(np.broadcast_to(self.t0, (1, 6)))
            t0, t0_scalar = self.t0, 0.0
        restart = self.gains.restart_on_violation
        code = ppsmc_step_packed(float(t), float(h), t0_scalar, uniform, t0, restart, x,
                                 bool(use_force), g, scalars, self.vehicle.model, self.restarts,
                                 violation, out, tau)
        if uniform and restart and code & VIOLATED:
            self.t0 = t0.copy()                                   # some axis restarted
        self._packed_step = (t, t0)
        return tau[0], code

    def packed_info(self):
        """The ``info`` of :meth:`step` for the last :meth:`step_packed`."""
        t, t0 = self._packed_step
        _, violation, out, _ = self._packed
        return self._finish(out, (), t, t0, violation.copy(), not isinstance(self.t0, np.ndarray))

    def step_batch(self, t, eta, nu, eta_d, eta_d_dot, eta_d_ddot, theta_hat):
        """:meth:`step` for float64 C-contiguous (B, 6) arrays, without building ``info``:
        (tau, (sliding terms (len(ROW), B, 6): rows ROW, time origins t0
        (B, 6), violation (B, 6), uniform)); the restart counts are in ``self.restarts``."""
        return self._step_kernel(t, eta, nu, eta_d, eta_d_dot, eta_d_ddot, theta_hat)
