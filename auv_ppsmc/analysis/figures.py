"""Figures like the paper's Figs. 4-11 (and the funnels of Fig. 3) from run data.

"Run data" is a plain mapping with the arrays ``t`` (T,), ``eta``, ``eta_d``, ``eta_dot``,
``eta_d_dot`` (T, 6), ``u`` (T, n thrusters), ``theta`` (T, 6, the true lumped disturbance) and,
when the controller uses one, ``theta_hat`` (T, 6, the observer's estimate), plus ``settings``
(:class:`~auv_ppsmc.config.Settings`). An offline :class:`~auv_ppsmc.core.simulate.Run` becomes
run data with :func:`run_data`; a run read back from a bag gives the same keys, so every figure
works on both. Each figure function takes ``runs``, a dict name -> run data drawn on the same
axes, and the path of the PNG to write, and returns that path.

Figures are drawn on :class:`matplotlib.figure.Figure` objects directly (the Agg canvas, no
pyplot state), so nothing here needs a display or leaks open figures.
"""

from collections import namedtuple
import os

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import LogLocator, MaxNLocator
import numpy as np

from auv_ppsmc.config import AXES
from auv_ppsmc.core import metrics
from auv_ppsmc.core.controllers import Asofntsmc, Ppsmc, Smc
from auv_ppsmc.core.controllers.ppsmc import PpsmcGains

DPI = 150
RUN_KEYS = ('t', 'eta', 'eta_d', 'eta_dot', 'eta_d_dot', 'u', 'theta', 'theta_hat')
LEVELS = (1e-4, 1e-6)                    # the paper's Fig. 8b accuracy levels, besides sigma_a
_USES_ESTIMATE = {c.name: c.uses_estimate for c in (Ppsmc, Smc, Asofntsmc)}
_SYMBOL = ('x', 'y', 'z', r'\phi', r'\theta', r'\psi')
_POSE_UNIT = ('m',) * 3 + ('rad',) * 3
_RATE_UNIT = ('m/s',) * 3 + ('rad/s',) * 3
_ACCEL_UNIT = (r'm/s$^2$',) * 3 + (r'rad/s$^2$',) * 3
_TIME_LABEL = 'time t (s)'


def run_data(run):
    """Run data of an offline Run; ``theta_hat`` only when the controller used an estimate."""
    data = {'t': run.t, 'settings': run.settings}
    for key in RUN_KEYS[1:]:
        data[key] = run.data[key]
    if not (run.settings['observer.enabled'] and _USES_ESTIMATE.get(run.controller, True)):
        del data['theta_hat']
    return data


def tracking_error(data):
    """e = eta - eta_d and e_dot = eta_dot - eta_d_dot, (T, 6) each."""
    return data['eta'] - data['eta_d'], data['eta_dot'] - data['eta_d_dot']


def energy_l1(data):
    """E = integral of sum_i |u_i| dt (N s), with the same rule as ``metrics`` (NaN -> 0)."""
    return float(np.sum(np.abs(np.nan_to_num(data['u']))) / data['settings']['rate_hz'])


# --- layout helpers ------------------------------------------------------------------------

def _colors(runs):
    """One colour per run, in the order of the dict."""
    return {name: f'C{i % 10}' for i, name in enumerate(runs)}


def _save(fig, out_path):
    """Write ``fig`` as a PNG at :data:`DPI` and return the path (the pixels of ``savefig``,
    drawn once: ``savefig`` draws a figure with a layout engine twice)."""
    os.makedirs(os.path.dirname(os.path.abspath(out_path)), exist_ok=True)
    fig.set_dpi(DPI)
    FigureCanvasAgg(fig).print_png(out_path)
    return out_path


def _axis_grid(title):
    """A 3 x 2 figure, positions x y z on the left, attitudes on the right; axes in AXES order."""
    fig = Figure(figsize=(12, 9), layout='constrained')
    grid = fig.subplots(3, 2, sharex=True)
    fig.suptitle(title, fontsize=14)
    axes = [grid[i % 3, i // 3] for i in range(6)]
    for ax in grid[-1]:
        ax.set_xlabel(_TIME_LABEL)
    for ax, name in zip(axes, AXES):
        ax.set_title(name)
        ax.grid(True, alpha=0.3)
    return fig, axes


def _legend(fig, ncols=4):
    """One legend for the whole figure, below the axes, without duplicate labels."""
    entries = {}
    for ax in fig.axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(label, handle)
    fig.legend(entries.values(), entries.keys(), loc='outside lower center',
               ncols=min(ncols, len(entries)), fontsize=10)


def _per_axis_lines(runs, out_path, title, value, ylabel, reference=None):
    """Per-axis figure of ``value(data)`` for each run, with ``reference(data)`` dashed."""
    fig, axes = _axis_grid(title)
    colors = _colors(runs)
    for name, data in runs.items():
        y = value(data)
        for i, ax in enumerate(axes):
            ax.plot(data['t'], y[:, i], color=colors[name], lw=1.3, label=name)
    if reference is not None:
        first = next(iter(runs.values()))
        y_ref = reference(first)
        for i, ax in enumerate(axes):
            ax.plot(first['t'], y_ref[:, i], 'k--', lw=1.2, label='reference')
    for i, ax in enumerate(axes):
        ax.set_ylabel(ylabel(i))
    _legend(fig)
    return _save(fig, out_path)


# --- the paper's figures -----------------------------------------------------------------------

def energy_bars(runs, out_path):
    """Fig. 4: bars of the energy E = integral of sum_i |u_i| dt per run, values printed."""
    fig = Figure(figsize=(7, 5), layout='constrained')
    ax = fig.subplots()
    names = list(runs)
    energy = [energy_l1(runs[n]) for n in names]
    colors = _colors(runs)
    bars = ax.bar(names, energy, color=[colors[n] for n in names], width=0.6)
    ax.bar_label(bars, labels=[f'{e:.1f}' for e in energy], padding=3)
    ax.set_ylabel(r'$E = \int \sum_i |u_i|\, dt$ (N s)')
    ax.set_xlabel('controller')
    duration = max(float(runs[n]['t'][-1] - runs[n]['t'][0]) for n in names)
    ax.set_title(f'Energy consumption over {duration:g} s')
    ax.set_ylim(0, 1.15 * max(energy + [1e-9]))
    ax.grid(True, axis='y', alpha=0.3)
    return _save(fig, out_path)


def track_3d(runs, out_path):
    """Fig. 5a: the 3D path of each run against the reference path (depth axis pointing down)."""
    fig = Figure(figsize=(9, 8), layout='constrained')
    ax = fig.add_subplot(projection='3d')
    colors = _colors(runs)
    for name, data in runs.items():
        eta = data['eta']
        ax.plot(eta[:, 0], eta[:, 1], eta[:, 2], color=colors[name], lw=1.4, label=name)
        ax.scatter(*eta[0, :3], color=colors[name], marker='o', s=30)
    ref = next(iter(runs.values()))['eta_d']
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], 'k--', lw=1.2, label='reference')
    ax.scatter(*ref[0, :3], color='k', marker='x', s=40, label='start (o: vehicle, x: ref.)')
    ax.invert_zaxis()
    ax.set_xlabel('x, north (m)')
    ax.set_ylabel('y, east (m)')
    ax.set_zlabel('z, depth (m)')
    ax.set_title('Trajectory tracking in 3D space')
    ax.legend(loc='upper left')
    return _save(fig, out_path)


def track_xy(runs, out_path):
    """Fig. 5b: the x-y projection of each run against the reference, equal scales."""
    fig = Figure(figsize=(8, 7.5), layout='constrained')
    ax = fig.subplots()
    colors = _colors(runs)
    for name, data in runs.items():
        eta = data['eta']
        ax.plot(eta[:, 0], eta[:, 1], color=colors[name], lw=1.4, label=name)
        ax.plot(eta[0, 0], eta[0, 1], 'o', color=colors[name])
    ref = next(iter(runs.values()))['eta_d']
    ax.plot(ref[:, 0], ref[:, 1], 'k--', lw=1.2, label='reference')
    ax.plot(ref[0, 0], ref[0, 1], 'kx', ms=8, label='start (o: vehicle, x: ref.)')
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x, north (m)')
    ax.set_ylabel('y, east (m)')
    ax.set_title('Trajectory tracking in the x-y plane')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best')
    return _save(fig, out_path)


def disturbance_estimates(runs, out_path):
    """Fig. 6: estimate theta_hat (dashed) vs true lumped disturbance theta (solid) per axis.

    Only the runs that carry ``theta_hat`` are drawn; returns None (no file) if none does.
    """
    runs = {n: d for n, d in runs.items() if 'theta_hat' in d}
    if not runs:
        return None
    fig, axes = _axis_grid('Lumped disturbance: observer estimate vs truth (earth frame)')
    colors = _colors(runs)
    for name, data in runs.items():
        for i, ax in enumerate(axes):
            ax.plot(data['t'], data['theta'][:, i], color=colors[name], lw=1.6, alpha=0.55,
                    label=f'{name}: true $\\Theta$')
            ax.plot(data['t'], data['theta_hat'][:, i], color=colors[name], lw=1.2, ls='--',
                    label=f'{name}: estimate $\\hat\\Theta$')
    for i, ax in enumerate(axes):
        ax.set_ylabel(f'$\\Theta_{{{_SYMBOL[i]}}}$ ({_ACCEL_UNIT[i]})')
    _legend(fig)
    return _save(fig, out_path)


def pose_tracking(runs, out_path):
    """Fig. 7: position and attitude eta of each run against the reference eta_d per axis."""
    return _per_axis_lines(
        runs, out_path, r'Position and attitude tracking: $\eta$ vs $\eta_d$',
        lambda d: d['eta'], lambda i: f'${_SYMBOL[i]}$ ({_POSE_UNIT[i]})',
        reference=lambda d: d['eta_d'])


def tracking_errors(runs, out_path):
    """Fig. 8a: tracking errors e = eta - eta_d per axis, linear scale."""
    return _per_axis_lines(
        runs, out_path, r'Tracking errors $e = \eta - \eta_d$',
        lambda d: tracking_error(d)[0], lambda i: f'$e_{{{_SYMBOL[i]}}}$ ({_POSE_UNIT[i]})')


def tracking_errors_log(runs, out_path):
    """Fig. 8b: |e| per axis on a log scale with the sigma_a bound, the 1e-4 / 1e-6 levels
    and T_a (the settings of the first run)."""
    fig, axes = _axis_grid(r'Tracking errors $|e|$, log scale')
    colors = _colors(runs)
    for name, data in runs.items():
        abs_e = np.abs(tracking_error(data)[0])
        for i, ax in enumerate(axes):
            ax.plot(data['t'], np.where(abs_e[:, i] > 0, abs_e[:, i], np.nan),
                    color=colors[name], lw=1.2, label=name)
    gains = PpsmcGains.from_settings(next(iter(runs.values()))['settings'])
    for i, ax in enumerate(axes):
        ax.set_yscale('log')
        ax.axhline(gains.sigma_a[i], color='r', lw=1.2, ls='--',
                   label=r'$\sigma_a$ (prescribed bound after $T_a$)')
        for level, style in zip(LEVELS, (':', '-.')):
            ax.axhline(level, color='0.35', lw=1.0, ls=style,
                       label=f'$|e| = 10^{{{np.log10(level):.0f}}}$')
        ax.axvline(gains.t_a[i], color='0.6', lw=1.0, ls='-', label='$T_a$')
        ax.yaxis.set_major_locator(LogLocator(base=10, numticks=6))
        ax.set_ylabel(f'$|e_{{{_SYMBOL[i]}}}|$ ({_POSE_UNIT[i]})')
    _legend(fig, ncols=6)
    return _save(fig, out_path)


def velocity_tracking(runs, out_path):
    """Fig. 9: earth-frame rates eta_dot of each run against eta_d_dot per axis."""
    return _per_axis_lines(
        runs, out_path, r'Linear and angular velocity tracking: $\dot\eta$ vs $\dot\eta_d$',
        lambda d: d['eta_dot'], lambda i: f'$\\dot {_SYMBOL[i]}$ ({_RATE_UNIT[i]})',
        reference=lambda d: d['eta_d_dot'])


def error_rates(runs, out_path):
    """Fig. 10: derivatives of the tracking errors e_dot = eta_dot - eta_d_dot per axis."""
    return _per_axis_lines(
        runs, out_path, r'Tracking-error derivatives $\dot e = \dot\eta - \dot\eta_d$',
        lambda d: tracking_error(d)[1],
        lambda i: f'$\\dot e_{{{_SYMBOL[i]}}}$ ({_RATE_UNIT[i]})')


def thrusts(runs, out_path):
    """Fig. 11: the thrust of every thruster over time, one panel per thruster."""
    first = next(iter(runs.values()))
    names = first['settings']['thrusters.names']
    ncols = 2
    nrows = -(-len(names) // ncols)
    fig = Figure(figsize=(12, 2.2 * nrows + 1.5), layout='constrained')
    grid = fig.subplots(nrows, ncols, sharex=True, squeeze=False)
    fig.suptitle('Thrusts of the thrusters', fontsize=14)
    axes = [grid[j % nrows, j // nrows] for j in range(len(names))]
    colors = _colors(runs)
    for name, data in runs.items():
        for j, ax in enumerate(axes):
            ax.plot(data['t'], data['u'][:, j], color=colors[name], lw=1.0, label=name)
    for ax, label in zip(axes, names):
        ax.set_title(f'thruster {label}')
        ax.set_ylabel(f'$u_{{{label}}}$ (N)')
        ax.grid(True, alpha=0.3)
    for ax in grid[-1]:
        ax.set_xlabel(_TIME_LABEL)
    _legend(fig)
    return _save(fig, out_path)


# --- funnels (paper Fig. 3, Definitions 1-2) -----------------------------------------------------

def _funnel_figure(runs, out_path, which):
    """zeta vs +-l_a (``which='a'``) or zeta_dot vs +-l_b (``'b'``) per axis, on a symlog
    scale that is linear within a tenth of the final bound sigma.

    The bounds are those of the first run's ``ppsmc.*`` settings; the legend says, per run,
    whether both funnels held at every sample (``metrics.funnels``).
    """
    key, bound, sigma = {'a': ('zeta', 'l_a', 'sigma_a'),
                         'b': ('zeta_dot', 'l_b', 'sigma_b')}[which]
    sym = {'a': r'\zeta', 'b': r'\dot\zeta'}[which]
    unit = {'a': _POSE_UNIT, 'b': _RATE_UNIT}[which]
    fig, axes = _axis_grid(f'Funnel: ${sym}$ inside $\\pm l_{which}(t)$ (symmetric log scale)')
    colors = _colors(runs)
    for name, data in runs.items():
        ft, held = metrics.funnels(data['t'], *tracking_error(data),
                                   PpsmcGains.from_settings(data['settings']))
        label = f'{name} ({"both funnels held" if held else "left a funnel"})'
        for i, ax in enumerate(axes):
            ax.plot(data['t'], ft[key][:, i], color=colors[name], lw=1.2, label=label)
    first = next(iter(runs.values()))
    gains = PpsmcGains.from_settings(first['settings'])
    l_bound = metrics.funnels(first['t'], *tracking_error(first), gains)[0][bound]
    for i, ax in enumerate(axes):
        ax.plot(first['t'], l_bound[:, i], 'k--', lw=1.2, label=f'$\\pm l_{which}$')
        ax.plot(first['t'], -l_bound[:, i], 'k--', lw=1.2)
        ax.set_yscale('symlog', linthresh=0.1 * getattr(gains, sigma)[i])
        ax.set_ylabel(f'${sym}_{{{_SYMBOL[i]}}}$ ({unit[i]})')
    _legend(fig)
    return _save(fig, out_path)


def funnel_zeta(runs, out_path):
    """Funnel of the transformed error: zeta = phi e against +-l_a per axis."""
    return _funnel_figure(runs, out_path, 'a')


def funnel_zeta_dot(runs, out_path):
    """Funnel of its rate: zeta_dot = phi_dot e + phi e_dot against +-l_b per axis."""
    return _funnel_figure(runs, out_path, 'b')


# --- all figures -------------------------------------------------------------------------------

FigureSpec = namedtuple('FigureSpec', 'stem draw caption')
FIGURES = (
    FigureSpec('fig04_energy', energy_bars, 'Energy consumption (cf. paper Fig. 4)'),
    FigureSpec('fig05a_track_3d', track_3d, '3D trajectory tracking (cf. Fig. 5a)'),
    FigureSpec('fig05b_track_xy', track_xy, 'Trajectory in the x-y plane (cf. Fig. 5b)'),
    FigureSpec('fig06_disturbance', disturbance_estimates,
               'Disturbance estimate vs true lumped disturbance (cf. Fig. 6)'),
    FigureSpec('fig07_pose', pose_tracking, 'Position and attitude tracking (cf. Fig. 7)'),
    FigureSpec('fig08a_errors', tracking_errors, 'Tracking errors (cf. Fig. 8a)'),
    FigureSpec('fig08b_errors_log', tracking_errors_log,
               'Tracking errors on a log scale with sigma_a, 1e-4, 1e-6 (cf. Fig. 8b)'),
    FigureSpec('fig09_velocity', velocity_tracking, 'Velocity tracking (cf. Fig. 9)'),
    FigureSpec('fig10_error_rates', error_rates, 'Tracking-error derivatives (cf. Fig. 10)'),
    FigureSpec('fig11_thrusts', thrusts, 'Thrusts (cf. Fig. 11)'),
    FigureSpec('funnel_zeta', funnel_zeta, 'Funnel of zeta = phi e against l_a (cf. Fig. 3)'),
    FigureSpec('funnel_zeta_dot', funnel_zeta_dot,
               'Funnel of zeta_dot against l_b (cf. Fig. 3)'),
)
CAPTIONS = {spec.stem: spec.caption for spec in FIGURES}


def write_all(runs, out_dir, prefix='', progress=None):
    """Write every figure of :data:`FIGURES` as ``out_dir/<prefix><stem>.png``.

    ``progress(done, total, path)`` is called after each figure. Figures that do not apply
    (no run with an estimate for Fig. 6) are skipped. Returns the list of paths written.
    """
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for done, spec in enumerate(FIGURES, 1):
        path = spec.draw(runs, os.path.join(out_dir, f'{prefix}{spec.stem}.png'))
        if path is not None:
            paths.append(path)
        if progress is not None:
            progress(done, len(FIGURES), path)
    return paths


# --- Monte-Carlo study -------------------------------------------------------------------------

def _log_bins(values, bins, include):
    """``bins`` log-spaced edges over positive ``values`` and ``include`` (the sigma_a line),
    so that the bars share the width of the whole log axis, however clustered the values."""
    low = min(np.min(values), include) / 1.5
    high = max(np.max(values), include) * 1.5
    return np.geomspace(low, high, bins + 1)


def montecarlo_histogram(values, out_path, initial_error_norms=None, sigma_a=0.01, bins=30,
                         title='Monte-Carlo study'):
    """Histogram of the max |e| after T_a per run (log-x, with the sigma_a line) and, if
    ``initial_error_norms`` is given, a second panel with the histogram of ||e(0)|| per run.

    ``values`` is (B,) or (B, 6) (then the max over the axes is taken). Non-finite values
    (diverged runs) and zeros cannot sit on a log axis: they are counted in the title.
    """
    values = np.asarray(values, float)
    if values.ndim == 2:
        values = np.max(values, axis=-1)
    shown = values[np.isfinite(values) & (values > 0)]
    panels = 1 if initial_error_norms is None else 2
    fig = Figure(figsize=(6.5 * panels, 5), layout='constrained')
    axes = fig.subplots(1, panels, squeeze=False)[0]
    ax = axes[0]
    if shown.size:
        ax.hist(shown, bins=_log_bins(shown, bins, sigma_a), color='C0', edgecolor='white')
    ax.set_xscale('log')
    ax.axvline(sigma_a, color='r', ls='--', lw=1.4, label=fr'$\sigma_a$ = {sigma_a:g}')
    inside = int(np.sum(shown < sigma_a))
    ax.set_title(f'max |e| after $T_a$: {inside} of {values.size} runs below $\\sigma_a$'
                 + (f', {values.size - shown.size} not shown' if shown.size < values.size
                    else ''))
    ax.set_xlabel(r'max$_{t \geq T_a}$ max$_i |e_i(t)|$ (m or rad)')
    ax.set_ylabel('runs')
    ax.legend()
    if initial_error_norms is not None:
        ax = axes[1]
        ax.hist(np.asarray(initial_error_norms, float), bins=bins, color='C1',
                edgecolor='white')
        ax.set_title('initial errors')
        ax.set_xlabel(r'$\|e(0)\|$ (m and rad together)')
        ax.set_ylabel('runs')
    for ax in axes:
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(True, alpha=0.3)
    fig.suptitle(title, fontsize=14)
    return _save(fig, out_path)


# --- gain tuning -----------------------------------------------------------------------------

def _front(x, y):
    """Indices of the points not beaten on both x and y (both minimised), by x."""
    order = np.lexsort((y, x))
    keep, best_y = [], np.inf
    for i in order:
        if y[i] < best_y:
            keep.append(i)
            best_y = y[i]
    return keep


def pareto_figure(points, out_path, start=None, best=None):
    """Error against energy and against thrust variation of the simulated trials of a tuning
    study, with the Pareto front of the feasible ones.

    ``points``: (energy_l1, thrust_total_variation, error, feasible) per trial; ``start`` and
    ``best``: (energy_l1, thrust_total_variation, error) or None. Error = the mean over runs of
    max|e|/sigma_a after T_a (log axis); non-finite values are left out.
    """
    fig = Figure(figsize=(12, 5), layout='constrained')
    axes = fig.subplots(1, 2)
    pts = np.array([p[:3] for p in points], float).reshape(-1, 3)
    feasible = np.array([bool(p[3]) for p in points], bool)
    finite = np.all(np.isfinite(pts), axis=1) & (pts[:, 2] > 0)
    ok, bad = finite & feasible, finite & ~feasible
    for ax, col, label in ((axes[0], 0, r'mean energy $\int\Sigma|u_i|dt$ (N s)'),
                           (axes[1], 1, 'mean thrust total variation (N)')):
        view = ok if np.sum(ok) >= 2 else finite        # zoom on the feasible trials
        outside = 0
        if np.any(view):
            margin = np.array([1.05, 1.05, 1.5])     # (log axes) x: energy, TV; y: error
            lo, hi = np.min(pts[view], axis=0) / margin, np.max(pts[view], axis=0) * margin
            inside = np.all((pts[:, [col, 2]] >= lo[[col, 2]])
                            & (pts[:, [col, 2]] <= hi[[col, 2]]), axis=1)
            outside = int(np.sum(bad & ~inside))
            ax.set_xlim(lo[col], hi[col])
            ax.set_ylim(lo[2], hi[2])
        ax.scatter(pts[bad, col], pts[bad, 2], marker='x', color='0.6',
                   label=f'funnels left in some run ({int(np.sum(bad))}'
                   + (f', {outside} outside the view)' if outside else ')'))
        ax.scatter(pts[ok, col], pts[ok, 2], color='C0', s=18,
                   label=f'feasible ({int(np.sum(ok))})')
        if np.any(ok):
            idx = np.flatnonzero(ok)
            front = idx[_front(pts[ok, col], pts[ok, 2])]
            ax.step(pts[front, col], pts[front, 2], where='post', color='C3', lw=1.5,
                    label='Pareto front')
            ax.scatter(pts[front, col], pts[front, 2], color='C3', s=30, zorder=3)
        for mark, style, name in ((start, dict(marker='s', color='k'), 'start'),
                                  (best, dict(marker='*', color='gold', edgecolor='k',
                                              s=220), 'best')):
            if mark and np.all(np.isfinite(mark)) and mark[2] > 0:
                ax.scatter([mark[col]], [mark[2]], zorder=4, label=name,
                           **dict(dict(s=60), **style))
        if np.any(finite):
            ax.set_xscale('log')
            ax.set_yscale('log')
        else:
            ax.text(0.5, 0.5, 'no simulated trial', ha='center', va='center',
                    transform=ax.transAxes)
        ax.set_xlabel(label)
        ax.set_ylabel(r'mean over runs of max $|e_i|/\sigma_{a,i}$ after $T_a$')
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(fontsize=8, loc='best')
    fig.suptitle('Gain tuning: error against energy and thrust variation', fontsize=14)
    return _save(fig, out_path)
