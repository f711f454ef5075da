"""Sampled-data stability check of a configuration against its control rate (``auv-ppsmc check``).

In: settings (a configuration) and the controller's name; optionally the delay in ticks. Out:
a report of loops (:func:`check`), each with its spectral radius, axis, verdict and detail.

Loops: ``ppsmc`` (after T_c, about perfect tracking, with the funnel-use margin; through the
state estimator ``ppsmc+estimator`` when it is on, for a true delay one tick either side),
``smc``, ``asofntsmc`` (with the integrated switching as a third state), ``observer`` (the
AFTSMDO's boundary-layer loops at its sub-step, :func:`observer_loop`); ``funnels``: the
funnel-width rule from the navigation errors (a discrete Lyapunov equation); ``authority``
(with ``stability.check_authority``): the wrench the scenario needs against every thruster's
limits. A loop passes when its radius is below 1 for every model gain in the uncertainty range.

The simulator warns or refuses by ``stability.policy``; the controller and observer nodes
refuse a live change that fails it under ``refuse``. The criterion, the loops' equations and
the results: docs/discretisation.md (section "The check, in detail").
"""

from dataclasses import dataclass, field
import functools
import warnings

import numpy as np
from scipy.linalg import expm, LinAlgWarning

from auv_ppsmc.core.controllers.asofntsmc import terminal_term
from auv_ppsmc.core.frames import _jacobian_batch
from auv_ppsmc.core.vehicle import Vehicle

AXES = ('x', 'y', 'z', 'roll', 'pitch', 'yaw')


#: Loops whose figure is a ratio (< 1 passes), with the word for a failure.
RATIO_LOOPS = {'funnels': ' TOO NARROW', 'authority': ' TOO LITTLE THRUST'}

#: Longest measurement/actuation delay (in control ticks) the check analyses; longer is unstable.
MAX_DELAY_TICKS = 50


class UnstableConfiguration(ValueError):
    """The configuration fails the sampled-data check and the policy is 'refuse'."""


@dataclass
class LoopResult:
    name: str
    spectral_radius: float
    axis: str
    ok: bool
    detail: str = ''


@dataclass
class StabilityReport:
    rate_hz: float
    loops: list = field(default_factory=list)

    @property
    def ok(self):
        return all(loop.ok for loop in self.loops)

    @property
    def margin(self):
        """1 - the largest spectral radius (negative: unstable)."""
        return 1.0 - max(loop.spectral_radius for loop in self.loops)

    def summary(self):
        parts = [f'{lp.name}: {"ratio" if lp.name in RATIO_LOOPS else "radius"} '
                 f'{lp.spectral_radius:.3f} on {lp.axis}'
                 f'{"" if lp.ok else RATIO_LOOPS.get(lp.name, " UNSTABLE")}'
                 f' ({lp.detail})' for lp in self.loops]
        state = 'stable' if self.ok else 'UNSTABLE'
        return f'sampled-data check at {self.rate_hz:g} Hz: {state}; ' + '; '.join(parts)

    def as_dict(self):
        return {'ok': self.ok, 'margin': self.margin, 'rate_hz': self.rate_hz,
                'loops': [vars(lp) for lp in self.loops]}


def _quiet(check_function):
    """Absurd gains (a boundary layer of 1e-300, say) overflow to inf or nan in the loop
    matrices: such a loop's radius is not < 1, so it is refused; the floating-point warnings
    on the way say nothing more and are silenced in the public checks."""
    @functools.wraps(check_function)
    def quiet(*args, **kwargs):
        with np.errstate(all='ignore'), warnings.catch_warnings():
            warnings.simplefilter('ignore', LinAlgWarning)
            return check_function(*args, **kwargs)
    return quiet


def _double_integrator_zoh(dt, gain):
    """Exact discretisation of e_ddot = gain u with u held over dt: (A, B)."""
    a = np.array([[1.0, dt], [0.0, 1.0]])
    b = gain * np.array([dt * dt / 2, dt])
    return a, b


def pd_loop_radius(dt, k_p, k_d, gain=1.0, delay_ticks=0, k_i=0.0, integral_on=None):
    """Spectral radius of u = -k_p e - k_d e_dot (+ w, w+ = w - dt k_i (c . [e, e_dot]))."""
    a, b = _double_integrator_zoh(dt, gain)
    k = np.array([k_p, k_d])
    n = 2 + delay_ticks + (1 if k_i else 0)
    m = np.zeros((n, n))
    iw = 2 + delay_ticks if k_i else None
    # u_k = -k x_k + w_k ; with delay the plant gets u_{k-d}
    if delay_ticks == 0:
        m[:2, :2] = a - np.outer(b, k)
        if k_i:
            m[:2, iw] = b
    else:
        m[:2, :2] = a
        m[:2, 2 + delay_ticks - 1] = b             # oldest stored command acts now
        m[2, :2] = -k                               # newest command
        if k_i:
            m[2, iw] = 1.0
        for i in range(1, delay_ticks):
            m[2 + i, 2 + i - 1] = 1.0
    if k_i:
        c = np.asarray(integral_on, float)
        m[iw, :2] = -dt * k_i * c
        m[iw, iw] = 1.0
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def _gain_range(settings):
    d = max(abs(settings['uncertainty.rigid_body']), abs(settings['uncertainty.added_mass']))
    d = min(d, 0.9)
    return np.array([1.0 / (1.0 + d), 1.0, 1.0 / (1.0 - d)])


def _worst(name, radii_by_axis, detail):
    i = int(np.argmax(radii_by_axis))
    r = float(radii_by_axis[i])
    return LoopResult(name, r, AXES[i], r < 1.0, detail)


def ppsmc_linear_gains(settings, funnel_use=None):
    """(a, k): the surface pole and the reaching rate of the PP-SMC after T_c (module doc)."""
    g = settings.group('ppsmc')
    funnel_use = settings['stability.funnel_use'] if funnel_use is None else funnel_use
    k1, k2, k3 = (np.asarray(g[k]) for k in ('k1', 'k2', 'k3'))
    sa, sb = np.asarray(g['sigma_a']), np.asarray(g['sigma_b'])
    h_b = 1.0 / sb ** 2
    a = k1 * sb ** 2 / sa ** 2 / (1.0 - funnel_use ** 2)
    k = k2 + k3 / g['boundary_layer'] + g['young_coefficient'] * h_b ** 2
    return a, k


def ppsmc_loop(settings, dt, gains, delay_ticks=0, funnel_use=None):
    a, k = ppsmc_linear_gains(settings, funnel_use)
    radii = [max(pd_loop_radius(dt, k[i] * a[i], k[i] + a[i], gn, delay_ticks)
                 for gn in gains) for i in range(6)]
    return _worst('ppsmc', radii, f'surface pole a = {a.max():.0f}/s, reaching '
                  f'k = {k.max():.0f}/s; a*dt = {a.max() * dt:.2f}')


def smc_loop(settings, dt, gains, delay_ticks=0):
    g = settings.group('smc')
    m_diag = np.diag(Vehicle.nominal(settings).mass_matrix)
    lam, kk = np.asarray(g['lambda_s']), np.asarray(g['k'])
    kb = kk + np.asarray(g['beta']) / (g['boundary_layer'] * m_diag)
    radii = [max(pd_loop_radius(dt, kb[i] * lam[i], lam[i] + kb[i], gn, delay_ticks)
                 for gn in gains) for i in range(6)]
    return _worst('smc', radii, f'switching gain beta/(b M) up to {kb.max():.0f}/s')


def asofntsmc_loop(settings, dt, gains, delay_ticks=0):
    g = settings.group('asofntsmc')
    k1, k2, k3 = (np.asarray(g[k]) for k in ('k1', 'k2', 'k3'))
    _, slope0 = terminal_term(np.zeros(1), g['exponent'], g['phi'])
    c = k1 + k2 * slope0[0]                       # s = e_dot + c e near e = 0
    k_i = g['b'] / g['boundary_layer']
    radii = []
    for i in range(6):
        k_p = k3[i] * c[i]
        k_d = c[i] + k3[i]       # -(K1 + K2 beta') e_dot - K3 (e_dot + c e)
        radii.append(max(pd_loop_radius(dt, k_p, k_d, gn, delay_ticks, k_i=k_i,
                                        integral_on=(c[i], 1.0)) for gn in gains))
    return _worst('asofntsmc', radii, f'integrated switching b/boundary = {k_i:.0f}/s')


@_quiet
def observer_loop(settings, dt):
    """Discrete linearised AFTSMDO sub-step map for (s1, Theta_tilde), worst over lambda1."""
    g = settings.group('observer')
    h = dt / g['substeps']
    b, l2, l3 = g['boundary_layer'], g['lambda2'], g['lambda3']
    worst = 0.0
    for lam1 in g['iota'] * np.geomspace(1.0, 1000.0, 31):
        c = 1.0 / (1.0 + h * lam1 / b)
        q = l3 * lam1 / b ** 2            # mu2 = q s1+ in the linear regime
        m = np.array([[c, c * h], [-h * q * c, 1.0 - h * l2 - h * h * q * c]])
        worst = max(worst, float(np.max(np.abs(np.linalg.eigvals(m)))))
    explicit_h = 2.0 / (l2 + l3 / b)
    return LoopResult('observer', worst, 'all', worst < 1.0,
                      f'sub-step {h * 1e3:.2f} ms (explicit Euler of Upsilon alone would '
                      f'need < {explicit_h * 1e3:.1f} ms)')


# --- measurements: delay, estimator, noise (issue 5) ------------------------------------------
def sensor_delay_ticks(settings):
    """The sensor model's largest latency in ticks (0 without a sensor model)."""
    return int(np.max(axis_delay_ticks(settings)))


def axis_delay_ticks(settings):
    """Per earth axis, the larger latency (ticks) of its pose channel and of the body-velocity
    channels its rate mixes (u, v, w for x, y, z; p, q, r for the angles)."""
    d = np.rint(np.asarray(settings['sensors.latency_s']) * settings['rate_hz']).astype(int)
    rate = np.array([d[6:9].max()] * 3 + [d[9:12].max()] * 3)
    return np.maximum(d[:6], rate)


def estimated_pd_loop(dt, k_p, k_d, gain, delay, est_delay, kalman_gain=None):
    """The linear loop of one axis measured ``delay`` ticks late, optionally through the
    estimator (``kalman_gain`` K (3 x 2), running ``est_delay`` ticks late with the forward
    prediction), with u = -k_p e_hat - k_d e_dot_hat on the plant e_ddot = gain u.

    Returns (M, N, c_x, c_u, d_u): z+ = M z + N w for the measurement noise w = [w_e, w_ed],
    true [e, e_dot] = c_x z and u = c_u z + d_u w.
    """
    a_p, b_p = _double_integrator_zoh(dt, gain)
    h2 = 0.5 * dt * dt
    f = np.array([[1.0, dt, h2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    g_in = np.array([h2, dt, 0.0])
    est = kalman_gain is not None
    n_d = est_delay if est else 0
    n_h = max(delay, 1)
    i_h, i_s = 2, 2 + 2 * n_h
    i_a = i_s + (3 if est else 0)
    n = i_a + (n_d + 1 if est else 0)

    def step(z, w):
        """One tick for the states ``z`` (n x c) and the noises ``w`` (2 x c), column by column
        (the loop is linear: its matrices are the images of unit columns, all in one pass)."""
        x = z[:2]
        hist = z[i_h:i_s]                                # n_h pairs, the newest first
        y = (x if delay == 0 else hist[2 * delay - 2:2 * delay]) + w
        if est:
            s, acc = z[i_s:i_a], z[i_a:n]
            s = f @ s + np.outer(g_in, acc[n_d])
            s = s + kalman_gain @ (y - s[:2])
            p = s
            for j in range(n_d):
                p = f @ p + np.outer(g_in, acc[n_d - 1 - j])
            e_hat, e_dot_hat = p[0], p[1]
        else:
            e_hat, e_dot_hat = y[0], y[1]
        u = -k_p * e_hat - k_d * e_dot_hat
        out = np.zeros((n, z.shape[1]))
        out[:2] = a_p @ x + np.outer(b_p, u)
        out[i_h:i_h + 2] = x
        out[i_h + 2:i_s] = hist[:-2]
        if est:
            out[i_s:i_a] = s
            out[i_a] = u
            out[i_a + 1:n] = acc[:-1]
        return out, u

    m, c_u = step(np.eye(n), np.zeros((2, n)))
    nn, d_u = step(np.zeros((n, 2)), np.eye(2))
    c_x = np.zeros((2, n))
    c_x[0, 0] = c_x[1, 1] = 1.0
    return m, nn, c_x, c_u, d_u


def _spectral_radius(m):
    return float(np.max(np.abs(np.linalg.eigvals(m))))


@functools.lru_cache(maxsize=4096)
def _estimated_radius(dt, k_p, k_d, gain, delay, est_delay, kalman_gain):
    """Spectral radius of :func:`estimated_pd_loop` (``kalman_gain`` as a tuple of rows, or
    None), cached: a live parameter change checks mostly the loops of the last one again."""
    kg = None if kalman_gain is None else np.array(kalman_gain)
    return _spectral_radius(estimated_pd_loop(dt, k_p, k_d, gain, delay, est_delay, kg)[0])


def _axis_noise(settings):
    """White std (pose, earth rate) per axis of the measurement: the sensor model's (noise and
    quantisation) if one is set, else the estimator's assumption."""
    from auv_ppsmc.core.navigation import SensorSpec
    spec = SensorSpec.from_settings(settings)
    if spec.active:
        white = spec.white_std()
    else:
        white = np.concatenate([settings['estimator.eta_std'], settings['estimator.nu_std']])
    return white[:6], _rate_std(settings, white[6:])


def _rate_std(settings, nu_values):
    """Body-velocity figures (6) as earth-rate figures per axis: the linear ones rotate (their
    norm bounds any axis; the root mean square for a std), the angular ones through T(theta)
    at the reference pitch (1 / cos theta)."""
    nu_values = np.asarray(nu_values, float)
    pitch = abs(settings['reference.helix.pitch']) if settings['reference.type'] == 'helix' \
        else 0.0
    sec = 1.0 / max(np.cos(pitch), 1e-3)
    lin = np.sqrt(np.mean(nu_values[:3] ** 2))
    ang = np.sqrt(np.mean(nu_values[3:] ** 2)) * sec
    return np.array([lin] * 3 + [ang] * 3)


def _kalman_gains(settings, dt):
    from auv_ppsmc.core.estimator import steady_state_gain
    eta_std = np.asarray(settings['estimator.eta_std'], float)
    rate_std = _rate_std(settings, settings['estimator.nu_std'])
    acc = np.asarray(settings['estimator.accel_std'], float)
    walk = np.asarray(settings['estimator.disturbance_walk'], float)
    return [steady_state_gain(dt, max(eta_std[i], 1e-9) ** 2, max(rate_std[i], 1e-9) ** 2,
                              acc[i], walk[i])[0] for i in range(6)]


def _loop_setup(settings, dt):
    a, k = ppsmc_linear_gains(settings)
    est = settings['estimator.enabled']
    d_est = (max(int(round(settings['estimator.pose_latency_s'] * settings['rate_hz'])),
                 int(round(settings['estimator.twist_latency_s'] * settings['rate_hz'])))
             if est else 0)
    kg = _kalman_gains(settings, dt) if est else [None] * 6
    return a, k, est, d_est, kg


def estimator_loop(settings, dt, gains, delay_ticks=None):
    """The PP-SMC loop through the estimator (module doc): stable for every model gain and
    every true delay within one tick of the estimator's assumed latency."""
    a, k, _, d_est, kg = _loop_setup(settings, dt)
    if delay_ticks is None:
        per_axis = [sorted({max(d_est - 1, 0), d_est, d_est + 1}
                           | {int(axis_delay_ticks(settings)[i])}) for i in range(6)]
    else:
        per_axis = [[int(delay_ticks)]] * 6
    radii = []
    for i in range(6):
        kg_i = None if kg[i] is None else tuple(map(tuple, np.asarray(kg[i]).tolist()))
        radii.append(max(_estimated_radius(float(dt), float(k[i] * a[i]), float(k[i] + a[i]),
                                           float(gn), int(d), int(d_est), kg_i)
                         for gn in gains for d in per_axis[i]))
    lo = min(min(d) for d in per_axis)
    hi = max(max(d) for d in per_axis)
    return _worst('ppsmc+estimator', radii, f'through the estimator (assumed latency '
                  f'{d_est} ticks), true latency {lo}..{hi} ticks')


def noise_response(settings, delay_ticks=None):
    """Stationary std of the true e, e_dot and of the commanded acceleration per axis under the
    white measurement noise (module doc), at the nominal model gain; None where unstable."""
    from scipy.linalg import solve_discrete_lyapunov
    dt = 1.0 / settings['rate_hz']
    delays = (axis_delay_ticks(settings) if delay_ticks is None
              else np.full(6, int(delay_ticks)))
    a, k, est, d_est, kg = _loop_setup(settings, dt)
    w_e, w_ed = _axis_noise(settings)
    out = {'e': np.full(6, np.nan), 'e_dot': np.full(6, np.nan), 'accel': np.full(6, np.nan)}
    for i in range(6):
        m, nn, c_x, c_u, d_u = estimated_pd_loop(dt, k[i] * a[i], k[i] + a[i], 1.0,
                                                 int(delays[i]), d_est, kg[i])
        if _spectral_radius(m) >= 1.0:
            continue
        w = np.diag([w_e[i] ** 2, w_ed[i] ** 2])
        sigma = solve_discrete_lyapunov(m, nn @ w @ nn.T)
        cov = c_x @ sigma @ c_x.T
        out['e'][i], out['e_dot'][i] = np.sqrt(max(cov[0, 0], 0.0)), np.sqrt(max(cov[1, 1], 0))
        out['accel'][i] = np.sqrt(max(float(c_u @ sigma @ c_u + d_u @ w @ d_u), 0.0))
    return out


def navigation_bounds(settings, horizon_s=None):
    """(B_eta, B_eta_dot) per axis: the navigation error a filter cannot remove (module doc)."""
    from auv_ppsmc.core.navigation import SensorSpec
    horizon_s = settings['duration_s'] if horizon_s is None else horizon_s
    b_eta = np.asarray(settings['estimator.eta_bias_bound'], float)
    b_rate = _rate_bound(settings, settings['estimator.nu_bias_bound'])
    spec = SensorSpec.from_settings(settings)
    if spec.active:
        bound = spec.bias_bound(horizon_s)
        b_eta = np.maximum(b_eta, bound[:6])
        b_rate = np.maximum(b_rate, _rate_bound(settings, bound[6:]))
    return b_eta, b_rate


def _rate_bound(settings, nu_bounds):
    nu_bounds = np.asarray(nu_bounds, float)
    scale = _rate_std(settings, np.ones(6))
    return np.array([np.linalg.norm(nu_bounds[:3])] * 3
                    + [np.linalg.norm(nu_bounds[3:]) * scale[3]] * 3)


def funnel_rule(settings, delay_ticks=None):
    """The funnel widths the measurement errors require (module doc): dict of arrays
    ``sigma_a``, ``sigma_b`` (required), ``b_eta``, ``b_eta_dot``, ``s_e``, ``s_e_dot``."""
    use = settings['stability.funnel_use']
    noise = noise_response(settings, delay_ticks)
    b_eta, b_rate = navigation_bounds(settings)
    s_e = np.where(np.isfinite(noise['e']), noise['e'], np.inf)
    s_ed = np.where(np.isfinite(noise['e_dot']), noise['e_dot'], np.inf)
    return {'sigma_a': (b_eta + 3 * s_e) / use, 'sigma_b': (b_rate + 3 * s_ed) / use,
            'b_eta': b_eta, 'b_eta_dot': b_rate, 's_e': s_e, 's_e_dot': s_ed,
            'accel_std': noise['accel']}


def funnel_loop(settings, delay_ticks=None, rule=None):
    """The funnel-width rule as a check: the largest required/configured sigma ratio
    (``rule``: :func:`funnel_rule` of these settings, if already computed)."""
    rule = funnel_rule(settings, delay_ticks) if rule is None else rule
    ra = rule['sigma_a'] / np.asarray(settings['ppsmc.sigma_a'])
    rb = rule['sigma_b'] / np.asarray(settings['ppsmc.sigma_b'])
    worst = np.maximum(ra, rb)
    i = int(np.argmax(worst))
    fmt = ', '.join(f'{AXES[j]} {rule["sigma_a"][j]:.3g}/{rule["sigma_b"][j]:.3g}'
                    for j in range(6))
    return LoopResult('funnels', float(worst[i]), AXES[i], bool(worst[i] < 1.0),
                      f'required sigma_a/sigma_b: {fmt}')


def _quintic_error(e0, t, t_c):
    """e, e_dot, e_ddot of the rest-to-rest quintic from e0 (t = 0) to 0 (t = T_c) (the
    minimum-jerk blend of core.reference.Waypoints), per axis."""
    s = np.clip(t[:, None] / t_c, 0.0, 1.0)
    b = s ** 3 * (10 - 15 * s + 6 * s * s)
    b1 = 30 * s ** 2 * (1 - s) ** 2 / t_c
    b2 = 60 * s * (1 - s) * (1 - 2 * s) / t_c ** 2
    return e0 * (1 - b), -e0 * b1, -e0 * b2


def _noise_wrench(nominal, rule=None):
    """3 sigma of the commanded acceleration the measurement noise causes through the PP-SMC
    loop (``rule``: its :func:`funnel_rule`), times the inertia; zero without one."""
    if rule is None:
        return np.zeros(6)
    accel = rule['accel_std']
    return 3.0 * np.where(np.isfinite(accel), accel, 0.0) * np.diag(nominal.mass_matrix)


def authority_demand(settings, t_c=None, samples=301, noise=None):
    """(t, ratio): the allocator's saturation ratio of the wrench the scenario asks for at each
    of ``samples`` times (module doc); ``t_c`` (6,) replaces ``ppsmc.t_c``; ``noise``: the
    noise wrench added along the demand (default none, :func:`_noise_wrench`)."""
    from auv_ppsmc.core.allocation import Allocator
    from auv_ppsmc.core.reference import make_reference
    t = np.linspace(0.0, settings['duration_s'], samples)
    eta_d, eta_d_dot, eta_d_ddot = (np.broadcast_to(r, (samples, 6))
                                    for r in make_reference(settings)(t))
    t_c = np.asarray(settings['ppsmc.t_c'] if t_c is None else t_c, float)
    e, e_dot, e_ddot = _quintic_error(np.asarray(settings['initial.eta']) - eta_d[0], t, t_c)
    eta, eta_dot, eta_ddot = eta_d + e, eta_d_dot + e_dot, eta_d_ddot + e_ddot
    nominal = Vehicle.nominal(settings)
    j_inv = _jacobian_batch(np.ascontiguousarray(eta, dtype=np.float64), True)
    nu = np.einsum('bij,bj->bi', j_inv, eta_dot)                  # nu = J(eta)^-1 eta_dot
    d = max(abs(settings['uncertainty.rigid_body']), abs(settings['uncertainty.added_mass']))
    tau = nominal.body_wrench_for(eta, nu, eta_ddot) * (1.0 + d)
    noise = np.zeros(6) if noise is None else noise
    tau = tau + np.sign(tau) * noise
    allocator = Allocator.from_settings(settings)
    u = tau @ allocator.pinv.T
    ratio = np.max(np.where(u > 0, u / allocator.upper, u / allocator.lower), axis=1)
    return t, ratio


def authority_loop(settings, rule=None):
    """The thrust-authority check (module doc) as a LoopResult (its ratio < 1 passes);
    ``rule``: the PP-SMC's :func:`funnel_rule` of these settings for the noise term (none
    without it: another controller, or no sensor model)."""
    noise = _noise_wrench(Vehicle.nominal(settings), rule)
    t, ratio = authority_demand(settings, noise=noise)
    i = int(np.argmax(ratio))
    peak = float(ratio[i])
    detail = (f'peak demand {peak:.2f} of the thrust limits at t = {t[i]:.1f} s (reference, '
              f'transient from the initial error within T_c, model error, noise)')
    if peak >= 1.0:
        t_c = np.asarray(settings['ppsmc.t_c'], float)

        def fits(scale):
            return np.max(authority_demand(settings, t_c * scale, noise=noise)[1]) < 1.0
        if not fits(10.0):
            detail += '; no T_c up to 10x fits (the reference itself asks too much)'
        else:
            lo, hi = 1.0, 10.0                      # bisection: lo does not fit, hi does
            for _ in range(8):
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if fits(mid) else (mid, hi)
            detail += f'; T_c >= {hi * t_c.max():.1f} s would fit'
    return LoopResult('authority', peak, 'all', peak < 1.0, detail)


def measurements_matter(settings):
    """Whether the configuration has a sensor model or an estimator (the extra loops apply)."""
    from auv_ppsmc.core.navigation import SensorSpec
    return bool(settings['estimator.enabled'] or SensorSpec.from_settings(settings).active)


@_quiet
def check(settings, controller=None, delay_ticks=None):
    """The report for ``controller`` (default settings' controller.type) and the observer;
    ``delay_ticks`` None: the sensor model's latency (module doc)."""
    dt = 1.0 / settings['rate_hz']
    gains = _gain_range(settings)
    name = controller or settings['controller.type']
    report = StabilityReport(settings['rate_hz'])
    delay_given = delay_ticks is not None
    delay_ticks = sensor_delay_ticks(settings) if delay_ticks is None else int(delay_ticks)
    estimated = name == 'ppsmc' and settings['estimator.enabled']
    if estimated:
        delay_ticks_est = max(delay_ticks, int(_loop_setup(settings, dt)[3]))
    else:
        delay_ticks_est = delay_ticks
    if delay_ticks_est > MAX_DELAY_TICKS:
        delay_ticks = delay_ticks_est
        # the loop matrices grow with the delay (and the estimator loop with its square):
        # a latency this long at this rate is refused outright instead of analysed
        report.loops.append(LoopResult('delay', float('inf'), 'all', False,
                                       f'latency of {delay_ticks} ticks exceeds the '
                                       f'{MAX_DELAY_TICKS} ticks the check analyses'))
        return report
    if name == 'ppsmc' and not estimated:
        report.loops.append(ppsmc_loop(settings, dt, gains, delay_ticks))
    elif estimated:
        report.loops.append(estimator_loop(settings, dt, gains,
                                           delay_ticks if delay_given else None))
    elif name == 'smc':
        report.loops.append(smc_loop(settings, dt, gains, delay_ticks))
    else:
        report.loops.append(asofntsmc_loop(settings, dt, gains, delay_ticks))
    rule = None
    if name == 'ppsmc' and measurements_matter(settings):
        rule = funnel_rule(settings, delay_ticks if delay_given else None)
        report.loops.append(funnel_loop(settings, rule=rule))
    if name == 'ppsmc' and settings['observer.enabled']:
        report.loops.append(observer_loop(settings, dt))
    if settings['stability.check_authority']:
        report.loops.append(authority_loop(settings, rule))
    return report


def continuous_check(dt, k_p, k_d):
    """Reference used by tests: the same loop via the matrix exponential (no closed forms)."""
    a_c = np.array([[0.0, 1.0], [0.0, 0.0]])
    b_c = np.array([[0.0], [1.0]])
    big = np.zeros((3, 3))
    big[:2, :2], big[:2, 2:] = a_c, b_c
    e = expm(big * dt)
    a, b = e[:2, :2], e[:2, 2]
    m = a - np.outer(b, [k_p, k_d])
    return float(np.max(np.abs(np.linalg.eigvals(m))))
