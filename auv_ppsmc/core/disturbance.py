"""Environmental disturbances: the paper's sinusoids (section 4) and an ocean current.

The paper's disturbance acts in the body frame on the left of eq. (4), in N and N m. Each axis
is a sum of three sinusoids; the table below is our reading of the flattened text
(docs/equations.md section 4): (amplitude, 'sin' or 'cos', frequency rad/s, phase rad).
"""

import numpy as np

from auv_ppsmc.core._jit import njit

PAPER_TERMS = (
    ((2, 'sin', 1 / 5, 1), (4, 'cos', 3 / 10, 2), (5, 'sin', 1 / 10, 3)),
    ((4, 'sin', 1 / 10, 3), (5, 'cos', 3 / 10, 3), (3, 'sin', 1 / 5, 4)),
    ((2, 'sin', 1 / 5, 4), (3, 'cos', 1 / 10, 5), (2, 'sin', 1 / 5, 3)),
    ((5, 'sin', 1 / 10, 2), (2, 'cos', 2 / 5, 3), (3, 'sin', 1 / 5, 2)),
    ((2, 'sin', 3 / 10, 2), (3, 'cos', 1 / 5, 6), (1, 'sin', 3 / 10, 3)),
    ((3, 'sin', 1 / 5, 5), (5, 'cos', 1 / 10, 3), (4, 'sin', 1 / 10, 3)),
)

# The same table as arrays (axis, term): amplitude, frequency, phase (+ pi/2 turns sin to cos).
_AMP = np.array([[a for a, _, _, _ in axis] for axis in PAPER_TERMS], float)
_FREQ = np.array([[w for _, _, w, _ in axis] for axis in PAPER_TERMS], float)
_PHASE = np.array([[ph + (np.pi / 2 if kind == 'cos' else 0.0) for _, kind, _, ph in axis]
                   for axis in PAPER_TERMS], float)


@njit
def _paper_kernel(times, scale, amp, freq, phase):
    out = np.empty((times.shape[0], 6))
    for k in range(times.shape[0]):
        for i in range(6):
            total = amp[i, 0] * np.sin(freq[i, 0] * times[k] + phase[i, 0])
            for j in range(1, amp.shape[1]):
                total += amp[i, j] * np.sin(freq[i, j] * times[k] + phase[i, j])
            out[k, i] = scale * total
    return out


@njit
def paper_disturbance_at(times, scale):
    """:func:`paper_disturbance` of a 1-D float64 array of times, callable from a kernel."""
    return _paper_kernel(times, scale, _AMP, _FREQ, _PHASE)


def paper_disturbance(t, scale=1.0):
    """tau_d(t) of the paper's section 4, body frame, N and N m; ``t`` scalar or array
    (result ``t.shape + (6,)``): sum_j a_ij sin(w_ij t + phi_ij) per axis i."""
    t = np.asarray(t, float)
    flat = np.ascontiguousarray(t.reshape(-1))
    return _paper_kernel(flat, float(scale), _AMP, _FREQ, _PHASE).reshape(t.shape + (6,))


class OceanCurrent:
    """An irrotational current, NED, constant or with a slow sinusoidal speed variation."""

    def __init__(self, velocity_ned=(0.0, 0.0, 0.0), amplitude=0.0, period_s=60.0):
        self.velocity = np.asarray(velocity_ned, float)
        self.amplitude = float(amplitude)
        self.omega = 2 * np.pi / float(period_s)
        self._active = bool(np.any(self.velocity != 0.0))

    @classmethod
    def from_settings(cls, settings):
        g = settings.group('disturbance.current')
        return cls(g['velocity'], g['amplitude'], g['period_s'])

    @property
    def active(self):
        """Whether there is a current at all (a non-zero velocity)."""
        return self._active

    def velocity_ned(self, t):
        """v_c(t) and its time derivative, both NED (m/s, m/s^2)."""
        k = 1 + self.amplitude * np.sin(self.omega * t)
        k_dot = self.amplitude * self.omega * np.cos(self.omega * t)
        return self.velocity * k, self.velocity * k_dot
