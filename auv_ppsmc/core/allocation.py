"""Thrust allocation for the 8-thruster vehicle (paper eq. 67) with limits and failures.

``B`` is built from the thruster positions r_i and unit directions d_i: column i is
``[d_i; r_i x d_i]``, so ``tau = B u``. The allocation is the right pseudo-inverse
``u = B^T (B B^T)^-1 tau`` (eq. 67) over the working thrusters; with failed thrusters the
columns are removed and the least-squares pseudo-inverse is used. Each thruster has its own
limits along its direction, ``lower_i < 0 < upper_i`` (:mod:`auv_ppsmc.core.thrusters`:
+-max_thrust, or a T200's forward and reverse thrust). Saturation either scales the whole
command by the largest ``u_i / limit_i`` (the limit of u_i's sign; keeps the wrench direction,
the default) or clips each thruster to its limits.
"""

from operator import le
import struct

import numpy as np

from auv_ppsmc.core import frames
from auv_ppsmc.core._jit import as_batch, njit
from auv_ppsmc.core.thrusters import ThrusterBank


def allocation_matrix(positions, directions):
    """B (6 x n) from positions (n x 3) and directions (n x 3), both body frame."""
    r = np.asarray(positions, float).reshape(-1, 3)
    d = np.asarray(directions, float).reshape(-1, 3)
    if r.shape != d.shape:
        raise ValueError('thruster positions and directions differ in count')
    norm = np.linalg.norm(d, axis=1)
    if np.any(norm < 1e-9):
        raise ValueError('a thruster direction is the zero vector')
    d = d / norm[:, None]
    return np.concatenate([d, frames.cross(r, d)], axis=1).T


@njit
def allocate_batch(tau, pinv, b_matrix, lower, upper, scale, failed):
    """Allocator.allocate for a (B, 6) batch: (u (B, n), B u (B, 6), ratio (B,)); ``lower``,
    ``upper`` (n,): each thruster's limits (lower < 0 < upper)."""
    u = np.empty((tau.shape[0], pinv.shape[0]))
    achieved = np.empty(tau.shape)
    ratio = np.empty(tau.shape[0])
    allocate_into(tau, pinv, b_matrix, lower, upper, scale, failed, u, achieved, ratio)
    return u, achieved, ratio


@njit
def allocate_into(tau, pinv, b_matrix, lower, upper, scale, failed, u, achieved, ratio):
    """:func:`allocate_batch` into given outputs ``u``, ``achieved``, ``ratio`` (no array made
    or returned: a node's per-tick call, :meth:`Allocator.allocate_one`)."""
    n = pinv.shape[0]
    t = np.empty(tau.shape[1])
    for b in range(tau.shape[0]):
        finite = True
        for i in range(tau.shape[1]):
            finite = finite and np.isfinite(tau[b, i])
        for i in range(tau.shape[1]):
            t[i] = tau[b, i] if finite else 0.0        # a non-finite wrench: zero thrust
        peak = 0.0
        for k in range(n):                             # u = B^+ tau (eq. 67)
            acc = 0.0
            for i in range(tau.shape[1]):
                acc += pinv[k, i] * t[i]
            u[b, k] = acc
            # |u_k| / the limit of its sign (= max|u| / max_thrust for symmetric limits)
            limit = upper[k] if acc > 0.0 else -lower[k]
            peak = np.maximum(peak, np.abs(acc) / limit)
        ratio[b] = np.maximum(peak, 1.0)
        for k in range(n):
            if scale:
                u[b, k] = u[b, k] / ratio[b]
            else:
                u[b, k] = np.minimum(np.maximum(u[b, k], lower[k]), upper[k])
            if failed[k]:
                u[b, k] = 0.0
        for i in range(tau.shape[1]):                  # achieved wrench B u
            acc = 0.0
            for k in range(n):
                acc += b_matrix[i, k] * u[b, k]
            achieved[b, i] = acc


def applied_wrench(b_matrix, failed, u, achieved):
    """The wrench thrusts ``u`` produce on a plant whose ``failed`` thrusters give nothing.

    ``achieved`` (the allocator's B u) is returned unchanged, bit for bit, when every failed
    thruster already has u = 0 (the allocator knows the failures); otherwise B u' with u' = u
    with the failed thrusters zeroed. ``u`` may be (n,) or (B, n).
    """
    u_eff = np.where(failed, 0.0, u)
    if np.array_equal(u_eff, u):
        return achieved
    return u_eff @ np.asarray(b_matrix, float).T


class ThrusterFault:
    """The scheduled failure of ``faults.*``: thruster ``index`` produces no thrust from
    scenario time ``time_s`` on; the allocator re-solves without it from ``time_s +
    detection_delay_s`` (fault detection and isolation assumed, after that delay).

    Both the offline simulator and the nodes (plant_sim, allocator) evaluate the masks at the
    scenario time of the tick (``k * dt`` exactly), so they switch at the same tick.
    """

    def __init__(self, index, time_s, detection_delay_s=0.0):
        self.index = int(index)
        self.time_s = float(time_s)
        self.detected_s = float(time_s) + float(detection_delay_s)

    @classmethod
    def from_settings(cls, settings):
        """The fault of ``settings``, or None when ``faults.thruster`` is -1."""
        g = settings.group('faults')
        if g['thruster'] < 0:
            return None
        return cls(g['thruster'], g['time_s'], g['detection_delay_s'])

    def _with(self, base, on):
        failed = np.array(base, bool)
        if on:
            failed[self.index] = True
        return failed

    def plant_failed(self, base, t):
        """Thrusters producing nothing at scenario time t: ``base`` plus the fault, once due."""
        return self._with(base, t >= self.time_s)

    def allocator_failed(self, base, t):
        """Thrusters the allocator leaves out at t: ``base`` plus the fault, once detected."""
        return self._with(base, t >= self.detected_s)


_PACK6 = struct.Struct('6d').pack_into      # six floats into a (1, 6) float64 buffer


class Allocator:
    """Wrench -> thruster forces; finite, within limits, failed thrusters at zero.

    ``lower``, ``upper``: per-thruster limits (default -+max_thrust); ``max_thrust`` is then
    the largest of their magnitudes.
    """

    def __init__(self, b_matrix, max_thrust, failed=None, saturation='scale', lower=None,
                 upper=None):
        self.b = np.asarray(b_matrix, float)
        self.n = self.b.shape[1]
        upper = np.full(self.n, float(max_thrust)) if upper is None else upper
        lower = -np.asarray(upper, float) if lower is None else lower
        self.upper = np.ascontiguousarray(upper, dtype=np.float64).reshape(self.n)
        self.lower = np.ascontiguousarray(lower, dtype=np.float64).reshape(self.n)
        self._limits = (self.lower.tolist(), self.upper.tolist())    # within_limits' floats
        self._scaled = (None, None, None)
        if not (np.all(self.upper > 0) and np.all(self.lower < 0)):
            raise ValueError('thrust limits must be lower < 0 < upper for every thruster')
        self.max_thrust = float(max(np.max(self.upper), np.max(-self.lower)))
        self.saturation = saturation
        self._kernel_args = None                    # ((b, pinv, failed), the kernel's arrays)
        self._one = np.zeros((1, 6))                # allocate_one's input
        self._one_out = (np.zeros((1, self.n)), np.zeros((1, 6)), np.zeros(1))
        self.set_failed(np.zeros(self.n, bool) if failed is None else failed)

    @classmethod
    def from_settings(cls, settings):
        g = settings.group('thrusters')
        bank = ThrusterBank.from_settings(settings)
        return cls(allocation_matrix(g['positions'], g['directions']), g['max_thrust'],
                   g['failed'], g['saturation'], bank.lower, bank.upper)

    def set_failed(self, failed):
        """Re-solve the allocation without the failed thrusters."""
        failed = np.asarray(failed, bool)
        if failed.shape != (self.n,):
            raise ValueError(f'failed needs {self.n} flags')
        self.failed = failed
        b_alive = self.b * (~failed)
        self.pinv = np.linalg.pinv(b_alive)         # eq. (67); = B^T (B B^T)^-1 at full rank
        self.rank = int(np.linalg.matrix_rank(b_alive))

    def allocate(self, tau):
        """(u, achieved wrench B u, saturation ratio >= 1 where limits cut the command).

        A non-finite wrench gives zero thrust (never a non-finite output).
        """
        (tau,), batch = as_batch(tau)
        u, achieved, ratio = self.allocate_batch(tau)
        return (u.reshape(batch + (u.shape[-1],)), achieved.reshape(batch + (6,)),
                ratio.reshape(batch))

    def allocate_batch(self, tau):
        """:meth:`allocate` for a float64 C-contiguous (B, 6) array: (u (B, n), B u, ratio)."""
        return allocate_batch(tau, *self._kernel_arrays())

    def allocate_one(self, tau):
        """:meth:`allocate` for six floats, in floats (a node's per-tick path: one kernel call
        and no numpy operation, docs/realtime.md): (u list of n, achieved list of 6, ratio)."""
        _PACK6(self._one, 0, *tau)
        u, achieved, ratio = self._one_out
        allocate_into(self._one, *self._kernel_arrays(), u, achieved, ratio)
        return u.tolist()[0], achieved.tolist()[0], ratio.tolist()[0]

    def _kernel_arrays(self):
        """The kernel's arguments after tau, made once per (b, pinv, failed)."""
        key = (self.b, self.pinv, self.failed)
        cached = self._kernel_args
        if cached is None or any(a is not b for a, b in zip(cached[0], key)):
            cached = self._kernel_args = (key, (
                np.ascontiguousarray(self.pinv, dtype=np.float64),
                np.ascontiguousarray(self.b, dtype=np.float64), self.lower, self.upper,
                self.saturation == 'scale', np.ascontiguousarray(self.failed, dtype=np.bool_)))
        return cached[1]

    def _scaled_limits(self, k):
        """The limits times ``k`` as float lists (cached for the last ``k``)."""
        if self._scaled[0] != k:
            lower, upper = self._limits
            self._scaled = (k, [lo * k for lo in lower], [hi * k for hi in upper])
        return self._scaled[1:]

    def within_limits(self, u, tolerance=1e-9):
        """Whether thrusts ``u`` (..., n) lie within every thruster's limits (relative
        ``tolerance``)."""
        k = 1 + tolerance
        if type(u) in (list, tuple) and len(u) == self.n:    # a node's command: no numpy
            lower, upper = self._scaled_limits(k)
            try:
                return all(map(le, lower, u)) and all(map(le, u, upper))
            except (TypeError, ValueError):                   # nested: numpy decides
                pass
        u = np.asarray(u, float)
        return bool(np.all(u <= self.upper * k) and np.all(u >= self.lower * k))
