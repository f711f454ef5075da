"""Rotations and the 6-DOF kinematic Jacobian (paper eqs. 1-4, Fossen 2021 ch. 2).

Conventions: NED earth frame, FRD body frame, ZYX Euler angles ``eta[3:] = (phi, theta, psi)``
(the paper's alpha, beta, gamma). Every function accepts a leading batch axis: ``eta`` has shape
``(..., 6)`` and matrices come back as ``(..., 3, 3)`` or ``(..., 6, 6)``.

The maths is written once, as per-sample kernels on scalar tuples (the other core modules call
them from their own kernels); the public functions are thin wrappers that run them over a
``(B, ...)`` batch.
"""

import math

import numpy as np

from auv_ppsmc.core._jit import as_batch, as_flat, njit

#: |cos(theta)| below this is treated as the Euler singularity theta = +-pi/2.
PITCH_SINGULARITY_COS = 1e-6


def skew(a):
    """S(a) with S(a) b = a x b, for ``a`` of shape (..., 3)."""
    a = np.asarray(a, dtype=float)
    z = np.zeros(a.shape[:-1])
    return np.stack([
        np.stack([z, -a[..., 2], a[..., 1]], -1),
        np.stack([a[..., 2], z, -a[..., 0]], -1),
        np.stack([-a[..., 1], a[..., 0], z], -1),
    ], -2)


def cross(a, b):
    """a x b along the last axis (faster than np.cross on small arrays)."""
    return np.stack([
        a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
        a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
        a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
    ], -1)


# --- per-sample kernels -----------------------------------------------------------------------
# One pose at a time, on scalar tuples (they live in registers; array views would cost an atomic
# reference count each): 3-vectors and 6-vectors are tuples, 3x3 matrices are row-major
# 9-tuples, and J = blkdiag(R, T) is used through its blocks.

@njit
def row6(a, b, c0=0):
    """a[b, c0:c0 + 6] as a 6-tuple."""
    return (a[b, c0], a[b, c0 + 1], a[b, c0 + 2], a[b, c0 + 3], a[b, c0 + 4], a[b, c0 + 5])


@njit
def tup6(a):
    """A length-6 1-D array as a 6-tuple."""
    return (a[0], a[1], a[2], a[3], a[4], a[5])


@njit
def store6(a, b, v, c0=0):
    """a[b, c0:c0 + 6] = v (a 6-tuple)."""
    a[b, c0], a[b, c0 + 1], a[b, c0 + 2] = v[0], v[1], v[2]
    a[b, c0 + 3], a[b, c0 + 4], a[b, c0 + 5] = v[3], v[4], v[5]


@njit
def add6(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3], a[4] + b[4], a[5] + b[5])


@njit
def sub6(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3], a[4] - b[4], a[5] - b[5])


@njit
def axpy6(x, c, y):
    """x + c y."""
    return (x[0] + c * y[0], x[1] + c * y[1], x[2] + c * y[2], x[3] + c * y[3],
            x[4] + c * y[4], x[5] + c * y[5])


@njit
def mat3_vec(m, x0, x1, x2):
    """M x for a row-major 9-tuple M."""
    return (m[0] * x0 + m[1] * x1 + m[2] * x2,
            m[3] * x0 + m[4] * x1 + m[5] * x2,
            m[6] * x0 + m[7] * x1 + m[8] * x2)


@njit
def mat3t_vec(m, x0, x1, x2):
    """M^T x for a row-major 9-tuple M."""
    return (m[0] * x0 + m[3] * x1 + m[6] * x2,
            m[1] * x0 + m[4] * x1 + m[7] * x2,
            m[2] * x0 + m[5] * x1 + m[8] * x2)


@njit
def angle_terms(eta):
    """cos and sin of phi, theta, psi and tan(theta): the trigonometry of one pose, computed
    once and shared by R, T, T^-1, T_dot and g(eta)."""
    phi, theta, psi = eta[3], eta[4], eta[5]
    return (np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.tan(theta),
            np.cos(psi), np.sin(psi))


@njit
def rotation(a):
    """R_b^n(phi, theta, psi) (paper eq. 2, Fossen eq. 2.18); ``a`` from angle_terms."""
    cphi, sphi, cth, sth, _, cpsi, spsi = a
    return (cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth,
            spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi,
            -sth, cth * sphi, cth * cphi)


@njit
def euler_rate(a):
    """T(phi, theta): body angular velocity to Euler-angle rates (paper eq. 3, Fossen 2.41)."""
    cphi, sphi, cth, _, tth, _, _ = a
    return (1.0, sphi * tth, cphi * tth,
            0.0, cphi, -sphi,
            0.0, sphi / cth, cphi / cth)


@njit
def euler_rate_inv(a):
    """T(phi, theta)^-1 in closed form (Fossen eq. 2.42)."""
    cphi, sphi, cth, sth, _, _, _ = a
    return (1.0, 0.0, -sth,
            0.0, cphi, cth * sphi,
            0.0, -sphi, cth * cphi)


@njit
def euler_rate_dot(a, phi_dot, theta_dot):
    """dT/dt = (dT/dphi) phi_dot + (dT/dtheta) theta_dot (used in J_dot, paper eq. 9)."""
    cphi, sphi, cth, sth, tth, _, _ = a
    sec2 = 1.0 / cth ** 2
    # dT/dphi = [[0, c tth, -s tth], [0, -s, -c], [0, c / cth, -s / cth]]
    # dT/dtheta = [[0, s sec2, c sec2], [0, 0, 0], [0, s sth sec2, c sth sec2]]
    return (0.0, cphi * tth * phi_dot + sphi * sec2 * theta_dot,
            -sphi * tth * phi_dot + cphi * sec2 * theta_dot,
            0.0, -sphi * phi_dot, -cphi * phi_dot,
            0.0, cphi / cth * phi_dot + sphi * sth * sec2 * theta_dot,
            -sphi / cth * phi_dot + cphi * sth * sec2 * theta_dot)


@njit
def rotation_times_skew(r, w):
    """R S(omega) (the top-left block of J_dot, eq. 9) as a 9-tuple."""
    wx, wy, wz = w
    # S(omega) = [[0, -wz, wy], [wz, 0, -wx], [-wy, wx, 0]]
    return (r[1] * wz - r[2] * wy, -r[0] * wz + r[2] * wx, r[0] * wy - r[1] * wx,
            r[4] * wz - r[5] * wy, -r[3] * wz + r[5] * wx, r[3] * wy - r[4] * wx,
            r[7] * wz - r[8] * wy, -r[6] * wz + r[8] * wx, r[6] * wy - r[7] * wx)


@njit
def euler_rates_of(t, nu):
    """(phi_dot, theta_dot, psi_dot) = T omega."""
    return mat3_vec(t, nu[3], nu[4], nu[5])


@njit
def jacobian_dot_blocks(a, r, nu):
    """The blocks (R S(omega), T_dot) of dJ/dt along the motion (paper eq. 9)."""
    t = euler_rate(a)
    phi_dot, theta_dot, _ = euler_rates_of(t, nu)
    return rotation_times_skew(r, (nu[3], nu[4], nu[5])), euler_rate_dot(a, phi_dot, theta_dot)


@njit
def blocks_times(top, bottom, v):
    """blkdiag(top, bottom) v for 9-tuple blocks and a 6-tuple v."""
    return mat3_vec(top, v[0], v[1], v[2]) + mat3_vec(bottom, v[3], v[4], v[5])


@njit
def blocks_t_times(top, bottom, v):
    """blkdiag(top, bottom)^T v."""
    return mat3t_vec(top, v[0], v[1], v[2]) + mat3t_vec(bottom, v[3], v[4], v[5])


@njit
def earth_rates_of(a, r, nu):
    """eta_dot = J(eta) nu = [R v, T omega] (paper eq. 1)."""
    return blocks_times(r, euler_rate(a), nu)


@njit
def jacobian_inv_times(a, r, v):
    """J(eta)^-1 v = [R^T v_1, T^-1 v_2] (closed form, needed by paper eqs. 5-15)."""
    return mat3t_vec(r, v[0], v[1], v[2]) + mat3_vec(euler_rate_inv(a), v[3], v[4], v[5])


@njit
def jacobian_dot_times(a, r, nu, v):
    """J_dot(eta, nu) v."""
    top, bottom = jacobian_dot_blocks(a, r, nu)
    return blocks_times(top, bottom, v)


@njit
def tracking_errors(eta, nu, eta_d, eta_d_dot):
    """Every controller's e = eta - eta_d and e_dot = J(eta) nu - eta_d_dot, with the angle
    terms and R of the pose (for the wrench): (e, e_dot, a, r)."""
    a = angle_terms(eta)
    r = rotation(a)
    return sub6(eta, eta_d), sub6(earth_rates_of(a, r, nu), eta_d_dot), a, r


# --- array-form entry points (for kernels that hold one sample in 1-D arrays) ----------------
@njit
def matvec(a, x, out):
    """out = A x (A n x m, x of length m, out of length n; out must not alias x)."""
    for i in range(a.shape[0]):
        acc = 0.0
        for j in range(a.shape[1]):
            acc += a[i, j] * x[j]
        out[i] = acc


@njit
def _fill_block(m, o, blk):
    for i in range(3):
        for k in range(3):
            m[o + i, o + k] = blk[3 * i + k]


@njit
def jacobian_into(eta, j):
    """J(eta) of a pose ``eta`` (length-6 array) into the 6x6 array j."""
    a = angle_terms(eta)
    j[:, :] = 0.0
    _fill_block(j, 0, rotation(a))
    _fill_block(j, 3, euler_rate(a))


@njit
def jacobian_inv_into(eta, j_inv):
    """J(eta)^-1 of a pose ``eta`` (length-6 array) into the 6x6 array j_inv."""
    a = angle_terms(eta)
    r = rotation(a)
    j_inv[:, :] = 0.0
    _fill_block(j_inv, 0, (r[0], r[3], r[6], r[1], r[4], r[7], r[2], r[5], r[8]))
    _fill_block(j_inv, 3, euler_rate_inv(a))


# --- batch kernels ----------------------------------------------------------------------------
@njit
def _store_block(out, b, o, m):
    for i in range(3):
        for k in range(3):
            out[b, o + i, o + k] = m[3 * i + k]


@njit
def _rotation_batch(angles):
    """R of each row (phi, theta, psi) of a (B, 3) batch."""
    out = np.empty((angles.shape[0], 3, 3))
    for b in range(angles.shape[0]):
        a = angle_terms((0.0, 0.0, 0.0, angles[b, 0], angles[b, 1], angles[b, 2]))
        _store_block(out, b, 0, rotation(a))
    return out


@njit
def _jacobian_batch(eta, inverse):
    out = np.zeros((eta.shape[0], 6, 6))
    for b in range(eta.shape[0]):
        a = angle_terms(row6(eta, b))
        r = rotation(a)
        if inverse:
            _store_block(out, b, 0, (r[0], r[3], r[6], r[1], r[4], r[7], r[2], r[5], r[8]))
            _store_block(out, b, 3, euler_rate_inv(a))
        else:
            _store_block(out, b, 0, r)
            _store_block(out, b, 3, euler_rate(a))
    return out


@njit
def _jacobian_dot_batch(eta, nu):
    out = np.zeros((eta.shape[0], 6, 6))
    for b in range(eta.shape[0]):
        a = angle_terms(row6(eta, b))
        top, bottom = jacobian_dot_blocks(a, rotation(a), row6(nu, b))
        _store_block(out, b, 0, top)
        _store_block(out, b, 3, bottom)
    return out


@njit
def earth_rates_batch(eta, nu):
    """eta_dot = J(eta) nu (paper eq. 1) for a (B, 6) batch."""
    out = np.empty((eta.shape[0], 6))
    for b in range(eta.shape[0]):
        a = angle_terms(row6(eta, b))
        store6(out, b, earth_rates_of(a, rotation(a), row6(nu, b)))
    return out


# --- public functions -------------------------------------------------------------------------
def rotation_zyx(phi, theta, psi):
    """R_b^n(phi, theta, psi): body to NED rotation (paper eq. 2, Fossen eq. 2.18)."""
    arrs, shape = as_flat(phi, theta, psi)
    return _rotation_batch(np.ascontiguousarray(np.stack(arrs, -1))).reshape(shape + (3, 3))


def jacobian(eta):
    """J(eta) = blkdiag(R, T), with eta_dot = J(eta) nu (paper eq. 1)."""
    (eta,), batch = as_batch(eta)
    return _jacobian_batch(eta, False).reshape(batch + (6, 6))


def jacobian_inv(eta):
    """J(eta)^-1 = blkdiag(R^T, T^-1) in closed form (needed by paper eqs. 5-15)."""
    (eta,), batch = as_batch(eta)
    return _jacobian_batch(eta, True).reshape(batch + (6, 6))


def jacobian_dot(eta, nu):
    """dJ/dt = blkdiag(R S(omega), T_dot) along the motion (paper eq. 9)."""
    (eta, nu), batch = as_batch(eta, nu)
    return _jacobian_dot_batch(eta, nu).reshape(batch + (6, 6))


def pitch_is_singular(theta, margin_cos=PITCH_SINGULARITY_COS):
    """True where theta is at (or numerically near) +-pi/2, where J(eta) has no inverse."""
    return np.abs(np.cos(theta)) <= margin_cos


def _quaternion(phi, theta, psi, cos, sin):
    """(x, y, z, w) of the ZYX Euler angles (Fossen eq. 2.83 reordered), with the given cos and
    sin (numpy's for arrays, math's for one sample)."""
    cr, sr = cos(phi / 2), sin(phi / 2)
    cp, sp = cos(theta / 2), sin(theta / 2)
    cy, sy = cos(psi / 2), sin(psi / 2)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def quaternion_from_euler(phi, theta, psi):
    """Unit quaternion (x, y, z, w) of the ZYX Euler angles, along a trailing axis."""
    return np.stack(_quaternion(phi, theta, psi, np.cos, np.sin), -1)


def quaternion_of_angles(phi, theta, psi):
    """The same for one sample, as a tuple of floats (the per-message path: no numpy)."""
    return _quaternion(float(phi), float(theta), float(psi), math.cos, math.sin)


def _euler(x, y, z, w, atan2, asin, clip):
    """ZYX Euler angles (phi, theta, psi) of a unit quaternion (Fossen eq. 2.84 reordered)."""
    return (atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
            asin(clip(2 * (w * y - z * x), -1.0, 1.0)),
            atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def euler_from_quaternion(q, psi_hint=None):
    """ZYX Euler angles of a quaternion (x, y, z, w); ``q`` need not be exactly unit.

    A quaternion carries yaw only modulo 2 pi. With ``psi_hint`` (e.g. the previous yaw), the
    returned yaw is the representative nearest to it, so an unbounded yaw (the paper's
    psi_d = 0.2 t) survives a round trip through a message.
    """
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    phi, theta, psi = _euler(q[..., 0], q[..., 1], q[..., 2], q[..., 3], np.arctan2,
                             np.arcsin, np.clip)
    if psi_hint is not None:
        psi = unwrap_to(psi, psi_hint)
    return np.stack([phi, theta, psi], -1)


def _clip(v, lo, hi):
    return lo if v < lo else hi if v > hi else v


def angles_of_quaternion(x, y, z, w, psi_hint=None):
    """:func:`euler_from_quaternion` for one sample, as a tuple of floats (no numpy): the
    arithmetic of :func:`_euler` and :func:`_clip` written out (one call per message)."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    s = 2 * (w * y - z * x)
    phi = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta = math.asin(-1.0 if s < -1.0 else 1.0 if s > 1.0 else s)
    psi = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    if psi_hint is not None:
        psi = psi_hint + (psi - psi_hint + math.pi) % (2 * math.pi) - math.pi
    return phi, theta, psi


def unwrap_to(angle, reference):
    """The angle equal to ``angle`` modulo 2 pi that lies nearest ``reference``."""
    return reference + np.mod(angle - reference + np.pi, 2 * np.pi) - np.pi
