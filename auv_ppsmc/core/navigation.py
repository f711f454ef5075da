"""The vehicle's navigation as the controller receives it: a sensor-error model per channel.

A real vehicle's navigation suite (a DVL-aided INS, a pressure sensor, a compass/gyro) gives the
controller the state with errors. This module models them per measured channel, seeded and
batch-capable, and is the ONE sensor object of the offline simulator and of ``plant_sim``.

Channels (``CHANNELS``): the 12 measured states, ``eta = x, y, z, roll, pitch, yaw`` (m, rad)
then ``nu = u, v, w, p, q, r`` (m/s, rad/s). Per channel c, at tick k (t_k = k dt):

1. turn-on bias, drawn once per run: ``b_c(0) = bias_c + bias_std_c N(0, 1)``;
   random walk: ``b_c(k) = b_c(k-1) + bias_walk_c sqrt(dt) N(0, 1)`` (std per sqrt(s));
2. the sample ``s_c(k) = Q_c(x_c(k) + b_c(k) + noise_std_c N(0, 1))`` with the quantiser
   ``Q_c(v) = q_c round(v / q_c)`` (q_c = 0: none);
3. latency: the value delivered at tick k is the sample of tick ``k - d_c``,
   ``d_c = round(latency_s_c / dt)`` whole ticks (before the start the sensor holds the first
   sample: the vehicle was at rest at x(0));
4. availability: a channel delivers a new value only on its update ticks (``k mod n_c = 0``,
   ``n_c = max(1, round(update_period_s_c / dt))``: sample-and-hold at the sensor's own rate,
   e.g. a DVL pinging at 5 Hz) and outside outages. An outage is a two-state Markov chain per
   channel: it starts with probability ``dropout_probability_c`` per tick and ends with
   probability ``dt / dropout_duration_s_c`` per tick (mean duration ``dropout_duration_s_c``).
   Channels of the same physical sensor (``GROUPS``: horizontal position, depth, attitude, DVL
   velocity, gyro rates) share the uniform draw, so with equal figures they drop together.
   A channel without a new value holds its last delivered value: that is what a driver that
   skips a message leaves on the topic (a stale value). ``fresh`` says which channels were new.

Random numbers come from one ``numpy`` Generator per sensor object, seeded by ``noise.seed``,
drawn as (B, 12) arrays per tick; run b of a batch of B is reproducible for the same B and seed
(a single run, B = 1, is the run the node graph makes). ``reseed_runs(seeds)`` gives every run
of the batch its own streams instead (:class:`RunStreams`, the Monte-Carlo study): run b's
errors then depend on its seed alone, whatever the batch it is simulated in. The legacy
``noise.eta_std`` / ``noise.nu_std`` are white noise added in quadrature to
``sensors.noise_std``.
"""

from dataclasses import dataclass, fields

import numpy as np

from auv_ppsmc.core._jit import njit, rows
from auv_ppsmc.core._settings import from_group

CHANNELS = ('x', 'y', 'z', 'roll', 'pitch', 'yaw', 'u', 'v', 'w', 'p', 'q', 'r')
#: Index of each channel in a 12-channel row (eta, then nu): CHANNEL.u == 6.
CHANNEL = rows('Channel', CHANNELS)
#: Physical sensor of each channel (shared outage draws): 0 horizontal position (INS/USBL),
#: 1 depth (pressure sensor), 2 attitude (INS/AHRS), 3 linear velocity (DVL), 4 rates (gyro).
GROUPS = np.array([0, 0, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4], dtype=np.int64)
N_GROUPS = 5
#: Rows of the kernel's per-channel table (NavigationSensor.table): noise std, quantum, bias
#: walk, and the probabilities per tick that an outage starts / ends.
SPEC = rows('SensorRow', 'noise_std quantization bias_walk drop_start drop_end')


@dataclass(frozen=True)
class SensorSpec:
    """Per-channel error figures (arrays of 12, the ``sensors.*`` parameters)."""

    noise_std: np.ndarray
    bias: np.ndarray
    bias_std: np.ndarray
    bias_walk: np.ndarray
    quantization: np.ndarray
    latency_s: np.ndarray
    update_period_s: np.ndarray
    dropout_probability: np.ndarray
    dropout_duration_s: np.ndarray

    @classmethod
    def from_settings(cls, settings):
        legacy = np.concatenate([settings['noise.eta_std'], settings['noise.nu_std']])
        noise = np.asarray(settings['sensors.noise_std'], float)
        return from_group(cls, settings, 'sensors', noise_std=np.sqrt(noise ** 2 + legacy ** 2))

    @classmethod
    def exact(cls):
        """No error at all."""
        return cls(**{k: np.zeros(12) for k in _FIELDS})

    def scaled(self, scale, latency=True, availability=True):
        """The same suite with every random/bias/quantisation figure times ``scale``; latency
        and availability (update period, dropouts) kept or removed (the noise sweep)."""
        s = float(scale)
        z = np.zeros(12)
        return SensorSpec(
            noise_std=self.noise_std * s, bias=self.bias * s, bias_std=self.bias_std * s,
            bias_walk=self.bias_walk * s, quantization=self.quantization * s,
            latency_s=self.latency_s if latency else z,
            update_period_s=self.update_period_s if availability else z,
            dropout_probability=self.dropout_probability if availability else z,
            dropout_duration_s=self.dropout_duration_s if availability else z)

    def delay_ticks(self, dt):
        """d_c: the latency of each channel in whole ticks."""
        return np.rint(self.latency_s / dt).astype(np.int64)

    def update_ticks(self, dt):
        """n_c: a new value every n_c ticks."""
        return np.maximum(1, np.rint(self.update_period_s / dt)).astype(np.int64)

    def white_std(self):
        """Std of the white part of each channel's error: noise and quantisation (q^2/12)."""
        return np.sqrt(self.noise_std ** 2 + self.quantization ** 2 / 12.0)

    def bias_bound(self, horizon_s, k=3.0):
        """|bias| + k (turn-on std and random walk over ``horizon_s``): the slowly varying error
        a filter cannot remove (per channel)."""
        drift = self.bias_walk * np.sqrt(horizon_s)
        return np.abs(self.bias) + k * np.hypot(self.bias_std, drift)

    @property
    def active(self):
        return bool(any(np.any(getattr(self, k) > 0) for k in _FIELDS
                        if k not in ('dropout_duration_s',)))


_FIELDS = tuple(f.name for f in fields(SensorSpec))


@njit
def measure_batch(k, first, x, bias, n_white, n_walk, u_drop, spec_table, delay, period, sq_dt,
                  ring, held, outage, fresh, out):
    """One tick of the sensor model for a (B, 12) batch of true states x (in place); ``first``:
    the first tick of this sensor (k = 0, or a sensor rebuilt during a run).

    ``spec_table`` rows SPEC. ``ring`` (D + 1, B, 12) holds the last samples
    (row k mod (D + 1) is written this tick); ``held`` the last delivered values; ``outage``
    the Markov state; ``n_white``/``n_walk`` (B, 12) standard normals and ``u_drop`` (B, 5)
    uniforms (zero-size when unused). Writes ``out`` (delivered values) and ``fresh``.
    """
    depth = ring.shape[0]
    slot = k % depth
    use_white = n_white.shape[0] > 0
    use_walk = n_walk.shape[0] > 0
    use_drop = u_drop.shape[0] > 0
    for b in range(x.shape[0]):
        for c in range(12):
            if use_walk:
                bias[b, c] += spec_table[SPEC.bias_walk, c] * sq_dt * n_walk[b, c]
            v = x[b, c] + bias[b, c]
            if use_white:
                v += spec_table[SPEC.noise_std, c] * n_white[b, c]
            q = spec_table[SPEC.quantization, c]
            if q > 0.0:
                v = q * np.rint(v / q)
            if first:
                for m in range(depth):            # before the start: the first sample
                    ring[m, b, c] = v
            else:
                ring[slot, b, c] = v
            if use_drop and not first:
                u = u_drop[b, GROUPS[c]]
                if outage[b, c]:
                    if u < spec_table[SPEC.drop_end, c]:
                        outage[b, c] = False
                elif u < spec_table[SPEC.drop_start, c]:
                    outage[b, c] = True
            new = first or (k % period[c] == 0 and not outage[b, c])
            if new:
                held[b, c] = ring[(k - delay[c]) % depth, b, c]
            fresh[b, c] = new
            out[b, c] = held[b, c]


class RunStreams:
    """Independent random streams per run: the turn-on bias, the white noise, the bias walk and
    the outage draws of run b come from four Generators of its own (children 0-3 of its
    SeedSequence), drawn ``block`` ticks ahead. A Generator's draws do not depend on how they
    are split into calls, so run b's k-th value depends on its seed alone: not on the batch,
    the block, or the other runs."""

    KINDS = ('bias', 'white', 'walk', 'drop')

    def __init__(self, seeds, block=256):
        self.block = int(block)
        self.gens = []
        for seed in seeds:
            seq = seed if isinstance(seed, np.random.SeedSequence) else (
                np.random.SeedSequence(seed))
            # the children of seq.spawn(4), built without touching seq's spawn counter
            self.gens.append([np.random.default_rng(np.random.SeedSequence(
                seq.entropy, spawn_key=tuple(seq.spawn_key) + (j,)))
                for j in range(len(self.KINDS))])
        self._buf = {}

    def __len__(self):
        return len(self.gens)

    def draw(self, kind, width):
        """The next (B, width) values of ``kind`` (standard normal; uniform in [0, 1) for
        'drop')."""
        j = self.KINDS.index(kind)
        buf, pos = self._buf.get(kind, (None, self.block))
        if pos == self.block:
            buf = np.empty((self.block, len(self.gens), width))
            for b, gens in enumerate(self.gens):
                g = gens[j]
                buf[:, b, :] = (g.random((self.block, width)) if kind == 'drop'
                                else g.standard_normal((self.block, width)))
            pos = 0
        self._buf[kind] = (buf, pos + 1)
        return buf[pos]


class NavigationSensor:
    """The measured state delivered to the controller side (see the module docstring).

    ``measure(t, x)`` takes the true state (B, 12) or (12,) at tick ``round(t / dt)`` and
    returns the delivered (eta, nu); ``fresh`` and ``error`` (delivered minus true, (B, 12))
    describe the last call. Ticks must be called in order, one call per tick; the first call
    (tick 0, or any tick for a sensor rebuilt during a run) fills the latency line with its
    sample.
    """

    def __init__(self, spec, dt, seed=1):
        self.spec = spec
        self.dt = float(dt)
        self.seed = seed
        self.run_seeds = None
        self.active = spec.active
        self.delay = spec.delay_ticks(self.dt)
        self.period = spec.update_ticks(self.dt)
        with np.errstate(divide='ignore'):
            end = np.where(spec.dropout_duration_s > 0,
                           np.minimum(self.dt / np.maximum(spec.dropout_duration_s, 1e-300),
                                      1.0), 1.0)
        self.table = np.ascontiguousarray(np.stack(type(SPEC)(
            noise_std=spec.noise_std, quantization=spec.quantization, bias_walk=spec.bias_walk,
            drop_start=np.clip(spec.dropout_probability, 0.0, 1.0), drop_end=end)),
            dtype=np.float64)
        self._use_white = bool(np.any(spec.noise_std > 0))
        self._use_walk = bool(np.any(spec.bias_walk > 0))
        self._use_drop = bool(np.any(spec.dropout_probability > 0))
        self._sqrt_dt = np.sqrt(self.dt)
        self._empty = (np.empty((0, 12)), np.empty((0, N_GROUPS)))     # draws not used
        self._one = (np.empty((1, 12)), np.empty((1, 12), bool))       # measure_one's
        self.reset()

    @classmethod
    def from_settings(cls, settings):
        return cls(SensorSpec.from_settings(settings), 1.0 / settings['rate_hz'],
                   settings['noise.seed'])

    def reseed(self, seed):
        """A new seed (an int or a sequence of ints, numpy SeedSequence style), then reset."""
        self.seed = seed
        self.run_seeds = None
        self.reset()

    def reseed_runs(self, seeds):
        """One seed per run of the batch (ints, sequences or SeedSequences): every run draws
        from streams of its own (:class:`RunStreams`), then reset."""
        self.run_seeds = list(seeds)
        self.reset()

    def reset(self):
        """Back to tick 0 with the seed's stream from its start (a new run)."""
        self.rng = np.random.default_rng(self.seed)
        self.streams = None if self.run_seeds is None else RunStreams(self.run_seeds)
        self.k = 0
        self.batch = None
        self.fresh = None
        self.error = None

    def _normal(self, kind, nb):
        if self.streams is None:
            return self.rng.standard_normal((nb, 12))
        return self.streams.draw(kind, 12)

    def _allocate(self, nb):
        if self.streams is not None and nb != len(self.streams):
            raise ValueError(f'sensor seeded for {len(self.streams)} runs, got a batch of {nb}')
        self.batch = nb
        draw = (self._normal('bias', nb) if np.any(self.spec.bias_std > 0)
                else np.zeros((nb, 12)))
        self.bias = np.array(self.spec.bias + self.spec.bias_std * draw, dtype=np.float64)
        depth = int(self.delay.max()) + 1
        self.ring = np.zeros((depth, nb, 12))
        self.held = np.zeros((nb, 12))
        self.outage = np.zeros((nb, 12), bool)
        self.fresh_all = np.ones((nb, 12), bool)

    def measure(self, t, x):
        """Delivered (eta, nu) for the true state x = [eta, nu] at time t (tick t / dt)."""
        x = np.asarray(x, float)
        shape = x.shape[:-1]
        xb = np.ascontiguousarray(x.reshape(-1, 12))
        nb = xb.shape[0]
        k = int(round(t / self.dt))
        first = self.batch is None
        if first:
            self._allocate(nb)
        elif nb != self.batch:
            raise ValueError(f'sensor allocated for a batch of {self.batch}, got {nb}')
        if not self.active:
            self.k = k + 1
            self.fresh = self.fresh_all.reshape(shape + (12,))
            self.error = np.zeros(shape + (12,))
            return x[..., :6], x[..., 6:]
        n_white, n_walk, u_drop = self._draws(nb, first)
        out = np.empty((nb, 12))
        fresh = np.empty((nb, 12), bool)
        measure_batch(k, first, xb, self.bias, n_white, n_walk, u_drop, self.table, self.delay,
                      self.period, self._sqrt_dt, self.ring, self.held, self.outage, fresh,
                      out)
        self.k = k + 1
        self.fresh = fresh.reshape(shape + (12,))
        self.error = (out - xb).reshape(shape + (12,))
        out = out.reshape(shape + (12,))
        return out[..., :6], out[..., 6:]

    def measure_one(self, t, x):
        """:meth:`measure` of one true state x ((12,) float64) as (eta, nu) lists of floats:
        the same draws and values, written into arrays kept for it, so that a tick makes one
        kernel call and no numpy operation (plant_sim's path); ``fresh`` and ``error`` are
        not kept (None). The first call, and any other x, take :meth:`measure`."""
        if (self.batch != 1 or not self.active or type(x) is not np.ndarray
                or x.shape != (12,) or x.dtype != np.float64 or not x.flags.c_contiguous):
            eta, nu = self.measure(t, x)
            return np.asarray(eta, float).tolist(), np.asarray(nu, float).tolist()
        k = int(round(t / self.dt))
        n_white, n_walk, u_drop = self._draws(1, False)
        out, fresh = self._one
        measure_batch(k, False, x.reshape(1, 12), self.bias, n_white, n_walk, u_drop,
                      self.table, self.delay, self.period, self._sqrt_dt, self.ring, self.held,
                      self.outage, fresh, out)
        self.k = k + 1
        self.fresh = self.error = None
        values = out.tolist()[0]
        return values[:6], values[6:]

    def _draws(self, nb, first):
        """This tick's random numbers: white noise, bias walk (not on the first call), dropout
        uniforms (not on the first call), in that order; empty where not used."""
        n_white = self._normal('white', nb) if self._use_white else self._empty[0]
        n_walk = self._normal('walk', nb) if self._use_walk and not first else self._empty[0]
        if not (self._use_drop and not first):
            u_drop = self._empty[1]
        elif self.streams is None:
            u_drop = self.rng.random((nb, N_GROUPS))
        else:
            u_drop = self.streams.draw('drop', N_GROUPS)
        return n_white, n_walk, u_drop
