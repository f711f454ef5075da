"""Reference trajectories eta_d(t) with analytic first and second derivatives.

``Helix`` is the paper's section-4 reference (x_d = 2 sin(t/5), y_d = 2 cos(t/5),
z_d = 0.1 t + 3, roll 0, pitch 0.4, yaw 0.2 t); yaw is unwrapped (it grows without bound).
``Waypoints`` joins poses at given times by quintic (minimum-jerk) segments at rest at each
waypoint. Each reference is a callable ``ref(t) -> (eta_d, eta_d_dot, eta_d_ddot)``.
"""

import math

import numpy as np


class Helix:
    """The paper's helix; parameters as in config 'reference.helix.*'."""

    def __init__(self, radius=2.0, omega=0.2, z0=3.0, z_rate=0.1, roll=0.0, pitch=0.4,
                 yaw0=0.0, yaw_rate=0.2):
        self.radius, self.omega = radius, omega
        self.z0, self.z_rate = z0, z_rate
        self.roll, self.pitch = roll, pitch
        self.yaw0, self.yaw_rate = yaw0, yaw_rate

    def _terms(self, t, sin, cos, zero, one):
        """The three 6-lists of eta_d, eta_d_dot, eta_d_ddot at t (scalars or arrays)."""
        r, w = self.radius, self.omega
        s, c = sin(w * t), cos(w * t)
        return ([r * s, r * c, self.z0 + self.z_rate * t, self.roll * one, self.pitch * one,
                 self.yaw0 + self.yaw_rate * t],
                [r * w * c, -r * w * s, self.z_rate * one, zero, zero, self.yaw_rate * one],
                [-r * w * w * s, -r * w * w * c, zero, zero, zero, zero])

    def at(self, t):
        """The three 6-lists of floats at one time t (the reference node's path: no numpy)."""
        return self._terms(float(t), math.sin, math.cos, 0.0, 1.0)

    def __call__(self, t):
        if np.ndim(t) == 0:
            return tuple(np.array(v) for v in self.at(t))
        t = np.asarray(t, float)
        terms = self._terms(t, np.sin, np.cos, np.zeros_like(t), np.ones_like(t))
        return tuple(np.stack(v, -1) for v in terms)


class Waypoints:
    """Rest-to-rest quintic segments between (t_i, eta_i); holds the last pose after."""

    def __init__(self, times, poses):
        self.times = np.asarray(times, float)
        self.poses = np.asarray(poses, float)
        if self.times.ndim != 1 or len(self.times) < 2 or np.any(np.diff(self.times) <= 0):
            raise ValueError('waypoint times must be increasing, at least two')
        if self.poses.shape != (len(self.times), 6):
            raise ValueError('waypoints need one 6-vector pose per time')

    @classmethod
    def from_flat(cls, flat):
        rows = np.asarray(flat, float).reshape(-1, 7)
        return cls(rows[:, 0], rows[:, 1:])

    def __call__(self, t):
        t = np.asarray(t, float)
        tc = np.clip(t, self.times[0], self.times[-1])
        i = np.clip(np.searchsorted(self.times, tc, side='right') - 1, 0, len(self.times) - 2)
        t0, t1 = self.times[i], self.times[i + 1]
        p0, p1 = self.poses[i], self.poses[i + 1]
        length = t1 - t0
        s = ((tc - t0) / length)[..., None]
        # minimum-jerk blend 10 s^3 - 15 s^4 + 6 s^5 and its derivatives
        b = s ** 3 * (10 - 15 * s + 6 * s * s)
        b1 = 30 * s ** 2 * (1 - s) ** 2 / length[..., None]
        b2 = 60 * s * (1 - s) * (1 - 2 * s) / length[..., None] ** 2
        moving = ((t >= self.times[0]) & (t <= self.times[-1]))[..., None]
        d = p1 - p0
        return p0 + b * d, np.where(moving, b1 * d, 0.0), np.where(moving, b2 * d, 0.0)


def make_reference(settings):
    """The reference named by 'reference.type'."""
    kind = settings['reference.type']
    if kind == 'helix':
        return Helix(**settings.group('reference.helix'))
    if kind == 'waypoints':
        return Waypoints.from_flat(settings['reference.waypoints.points'])
    raise ValueError(f'unknown reference.type {kind!r}')
