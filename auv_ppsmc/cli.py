"""``auv-ppsmc``: the command-line tool.

Subcommands: ``sim`` (one offline run), ``compare`` (the three controllers on one scenario,
with the report and figures), ``montecarlo`` (the "any initial condition" study, in this
process or on a Dask cluster with ``--scheduler``), ``tune`` (gain tuning with Optuna; the
``cluster`` extra), ``check`` (the sampled-data stability check), ``config`` (print a complete
parameter file), and, with the ROS 2 graph, ``launch``, ``replay``, ``report`` and ``recover``
(repair a bag whose recorder was killed).

Expected mistakes (a missing or malformed file, an invalid parameter) print one line naming
the file or parameter and exit with status 2; no traceback.
"""

import argparse
import json
import os
import sys

import numpy as np

from auv_ppsmc import config
from auv_ppsmc.config import ConfigError

EXIT_USAGE = 2


def _add_config_args(p):
    p.add_argument('--config', action='append', default=[], metavar='YAML',
                   help='ROS 2 parameter file; may be given more than once, later files '
                        'override earlier ones (a bare name like "paper" means the '
                        'packaged config/paper.yaml). Default: config/default.yaml')
    p.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                   help='override one parameter (YAML value), e.g. --set rate_hz=200.0')


def _add_scheduler_args(p):
    p.add_argument('--scheduler', metavar='ADDRESS',
                   help='run the batches on a Dask cluster: a scheduler address '
                        '(tcp://HOST:8786) or local:N (N worker processes on this machine); '
                        'needs the cluster extra')
    p.add_argument('--retries', type=int, default=2,
                   help='with --scheduler: tries again of a batch that failed (default 2)')


def load(args, extra=()):
    paths = [config.resolve_config(p) for p in (args.config or ['default'])]
    return config.load_settings(paths, list(args.set) + list(extra))


def _progress(label, unit='tick', total=0):
    """A :class:`auv_ppsmc.progress.Progress` on stderr (a bar on a terminal, else lines)."""
    from auv_ppsmc.progress import Progress
    return Progress(total, label, unit=unit)


def _write_json(path, obj):
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    with open(path, 'w', encoding='utf-8') as f:
        json.dump(obj, f, indent=2, allow_nan=False)
        f.write('\n')


def _fmt(v):
    if v is None:
        return 'never'
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return f'{v:.3g}'
    return str(v)


def _summary_lines(m):
    lines = [f"{m['controller']} at {m['rate_hz']:g} Hz, {m['duration_s']:g} s: "
             f"diverged={_fmt(m['diverged'])} funnels_held={_fmt(m['funnels_held'])}"]
    for key in ('settling_time_s', 'settling_time_1e-4_s', 'settling_time_1e-6_s',
                'max_abs_error_after_Ta'):
        lines.append(f'  {key:24s} ' + ' '.join(f'{ax}={_fmt(v)}'
                                                for ax, v in m[key].items()))
    lines.append(f"  energy_l1={_fmt(m['energy_l1'])} N s  peak_thrust={_fmt(m['peak_thrust'])}"
                 f" N  TV(u)={_fmt(m['thrust_total_variation'])} N  "
                 f"wall={m['wall_time_s']:.2f} s")
    for w in m.get('warnings', []):
        lines.append(f'  WARNING: {w}')
    return lines


def cmd_sim(args):
    from auv_ppsmc.core.metrics import metrics_of_run
    from auv_ppsmc.core.simulate import simulate
    extra = [f'controller.type={args.controller}'] if args.controller else []
    settings = load(args, extra)
    with _progress('sim') as progress:
        run = simulate(settings, duration=args.duration, progress=progress)
    m = metrics_of_run(run)
    if args.json:
        _write_json(args.json, m)
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        np.savez_compressed(args.out, t=run.t, diverged_at=run.diverged_at, **run.data)
    if not args.quiet:
        print('\n'.join(_summary_lines(m)))
    return 0


def cmd_compare(args):
    from auv_ppsmc.analysis import report
    from auv_ppsmc.analysis.figures import run_data
    from auv_ppsmc.core.metrics import metrics_of_run
    from auv_ppsmc.core.simulate import simulate
    settings = load(args)
    runs, metrics = {}, {}
    for name in args.controllers.split(','):
        with _progress(name) as progress:
            run = simulate(settings, controller=name, duration=args.duration,
                           progress=progress)
        runs[name] = run_data(run)
        metrics[name] = metrics_of_run(run)
        print('\n'.join(_summary_lines(metrics[name])))
    os.makedirs(args.out, exist_ok=True)
    _write_json(os.path.join(args.out, 'metrics.json'), metrics)
    path = report.write_report(args.out, runs, metrics,
                               title=f'Comparison: {", ".join(metrics)}',
                               notes=[f'configuration: {", ".join(args.config or ["default"])}'
                                      + (f'; overrides: {" ".join(args.set)}' if args.set
                                         else '')])
    print(f'report: {path}')
    return 0


def _chunk(args):
    if args.chunk < 1:
        raise ConfigError('--chunk must be >= 1')
    return args.chunk


def cmd_montecarlo(args):
    from auv_ppsmc.analysis.montecarlo import run_study
    if args.scheduler:
        from auv_ppsmc.analysis import cluster
        cluster.parse_scheduler(args.scheduler)
        cluster.require('--scheduler')
    settings = load(args)
    if args.runs < 1:
        raise ConfigError('--runs must be >= 1')
    if args.retries < 0:
        raise ConfigError('--retries must be >= 0')
    study = (settings, args.runs, args.seed, args.position_spread, args.angle_spread)
    with _progress('montecarlo', 'run', args.runs) as progress:
        if not args.scheduler:
            summary, per_run = run_study(*study, chunk=_chunk(args), progress=progress)
        else:
            summary, per_run = _montecarlo_on_cluster(args, study, progress)
    if args.json:
        _write_json(args.json, summary)
    if args.out:
        from auv_ppsmc.analysis.figures import montecarlo_histogram
        os.makedirs(args.out, exist_ok=True)
        montecarlo_histogram(per_run['max_abs_error_after_Ta'],
                             os.path.join(args.out, 'montecarlo.png'),
                             initial_error_norms=per_run['initial_error_norm'],
                             sigma_a=min(settings['ppsmc.sigma_a']))
    print(f"{summary['runs']} runs ({summary['controller']}, {summary['rate_hz']:g} Hz): "
          f"funnels held {100 * summary['funnels_held_share']:.1f} %, "
          f"|e| < sigma_a after T_a {100 * summary['inside_sigma_after_Ta_share']:.1f} %, "
          f"diverged {100 * summary['diverged_share']:.1f} %, "
          f"wall {summary['wall_time_s']:.1f} s")
    return 0


def _montecarlo_on_cluster(args, study, progress):
    from auv_ppsmc.analysis import cluster
    from auv_ppsmc.analysis.montecarlo import BatchStore, run_study, study_identity
    settings = study[0]
    store = None
    if args.out:
        store = BatchStore(args.out, study_identity(settings, *study[2:]), settings)
    with cluster.connect(args.scheduler) as client:
        try:
            summary, per_run = run_study(*study, chunk=_chunk(args), progress=progress,
                                         executor=cluster.DaskExecutor(client, args.retries),
                                         store=store)
        except KeyboardInterrupt:
            if store is not None:
                print(f'auv-ppsmc montecarlo: {len(store.ranges())} batches are stored in '
                      f'{store.batch_dir}: the same command resumes the study',
                      file=sys.stderr)
            raise
        summary.update(cluster.describe(args.scheduler, client))
    return summary, per_run


def cmd_tune(args):
    from auv_ppsmc.analysis import cluster
    from auv_ppsmc.analysis.tune import Batch, Checks, tune
    if args.scheduler:
        cluster.parse_scheduler(args.scheduler)
    cluster.require('auv-ppsmc tune', ('optuna',))
    if args.scheduler:
        cluster.require('--scheduler')
    settings = load(args)
    for name in ('runs', 'trials', 'parallel', 'holdout_runs', 'confirm_runs'):
        if getattr(args, name) is not None and getattr(args, name) < 1:
            raise ConfigError(f'--{name.replace("_", "-")} must be >= 1')
    if args.retries < 0:
        raise ConfigError('--retries must be >= 0')
    batch = Batch(runs=args.runs, seed=args.seed, position_spread=args.position_spread,
                  angle_spread=args.angle_spread, duration=args.duration,
                  chunk=_chunk(args))
    sources = list(args.config or ['default']) + [f'--set {s}' for s in args.set]
    if args.confirm < 0:
        raise ConfigError('--confirm must be >= 0')
    checks = Checks(confirm=args.confirm, confirm_runs=args.confirm_runs,
                    holdout_runs=args.holdout_runs, holdout_seed=args.holdout_seed)
    options = dict(batch=batch, objective=args.objective, sampler=args.sampler,
                   storage=args.storage, study_name=args.study_name, parallel=args.parallel,
                   stability_margin=args.stability_margin, checks=checks, sources=sources)
    try:
        with _progress('tune', 'trial', args.trials) as progress:
            if not args.scheduler:
                result = tune(settings, args.trials, args.out, progress=progress, **options)
            else:
                with cluster.connect(args.scheduler) as client:
                    result = tune(settings, args.trials, args.out, progress=progress,
                                  executor=cluster.DaskExecutor(client, args.retries),
                                  **options)
    except KeyboardInterrupt:
        print(f'auv-ppsmc tune: the finished trials are stored in '
              f'{args.storage or os.path.join(args.out, "study.journal")}: the same command '
              'resumes the study', file=sys.stderr)
        raise
    print(f"{result['trials']} trials, {result['feasible']} feasible; report: "
          f"{result['report']}")
    if result['best'] is None:
        print('auv-ppsmc tune: no feasible trial (none passed the check and held its funnels '
              'in every run, confirmation batch included); no parameter file written',
              file=sys.stderr)
        return 1
    for name, h in result['holdout'].items():
        print(f"  held-out {name}: funnels held {100 * h['funnels_held_share']:.1f} %, "
              f"mean {args.objective} {h['objective']:.6g}, error {h['error']:.3g}")
    print(f"best: trial {result['best']} -> {result['best_yaml']}")
    return 0


def cmd_check(args):
    from auv_ppsmc.core import stability
    settings = load(args)
    names = [args.controller] if args.controller else [settings['controller.type']]
    ok = True
    for name in names:
        report = stability.check(settings, controller=name, delay_ticks=args.delay_ticks)
        print(report.summary())
        ok &= report.ok
    return 0 if ok else 1


def cmd_config(args):
    sys.stdout.write(config.dump_parameter_file(load(args)))
    return 0


def cmd_launch(args):
    from auv_ppsmc.ros.graph import launch
    paths = [config.resolve_config(p) for p in (args.config or ['default'])]
    if args.bag and os.path.isdir(args.bag) and os.listdir(args.bag):
        raise ConfigError(f'{args.bag}: the bag folder exists and is not empty')
    if args.compose and args.respawn:
        raise ConfigError('--respawn needs one process per node: not with --compose')
    if args.stale_timeout_periods is not None and not args.stale_timeout_periods > 0:
        raise ConfigError('--stale-timeout-periods must be > 0')
    if args.late_timeout_periods is not None and not args.late_timeout_periods >= 0:
        raise ConfigError('--late-timeout-periods must be >= 0')
    if not 0 <= args.realtime_priority <= 99:
        raise ConfigError('--realtime-priority must be 0 (off) to 99')
    if args.cpu_latency_us < -1:
        raise ConfigError('--cpu-latency-us must be -1 (no request) or >= 0')
    if args.analysis_period_ticks is not None and args.analysis_period_ticks < 0:
        raise ConfigError('--analysis-period-ticks must be >= 0')
    node_parameters = {k: float(v) for k, v in (
        ('stale_timeout_periods', args.stale_timeout_periods),
        ('late_timeout_periods', args.late_timeout_periods)) if v is not None}
    if args.analysis_period_ticks is not None:
        node_parameters['analysis_period_ticks'] = args.analysis_period_ticks
    result = launch(paths, args.set, duration=args.duration, bag_dir=args.bag,
                    domain_id=args.domain_id, real_time=args.real_time,
                    respawn=args.respawn, respawn_delay=args.respawn_delay,
                    node_parameters=node_parameters, compose=args.compose,
                    realtime_priority=0 if args.no_realtime_priority else args.realtime_priority,
                    cpu_latency_us=args.cpu_latency_us, progress=True)
    if os.path.isdir(result.bag_path):
        _write_json(os.path.join(result.bag_path, 'launch.json'), {
            'wall_time_s': result.run_wall_time_s, 'launch_wall_time_s': result.wall_time_s,
            'ticks': result.ticks, 'exit_status': result.exit_status,
            'real_time': args.real_time, 'reason': result.reason,
            'recorder_counts': result.recorder_counts, 'restarts': result.restarts})
    if result.exit_status != 0 or result.interrupted:
        print(f'auv-ppsmc launch: {result.reason or "run did not complete"}; bag (possibly '
              f'partial): {result.bag_path}', file=sys.stderr)
        return result.exit_status
    print(f'bag: {result.bag_path} ({result.ticks} ticks, {result.run_wall_time_s:.1f} s)')
    if args.no_report:
        return 0
    out = args.report_out or os.path.join(result.bag_path, 'report')
    report_args = argparse.Namespace(bag=result.bag_path, out=out, config=[], set=[],
                                     json=os.path.join(out, 'metrics.json'))
    return cmd_report(report_args)


def _confirm(question):
    """Ask a yes/no question when a person is at the terminal; False otherwise."""
    if not (sys.stdin.isatty() and sys.stderr.isatty()):
        return False
    print(question, end='', file=sys.stderr, flush=True)
    try:
        return input().strip().lower() in ('y', 'yes')
    except EOFError:
        return False


def _readable_bag(bag, repair=False):
    """Check that ``bag`` opens; a bag that needs repair is repaired when ``repair`` (or when
    the person at the terminal says so), else its one-line error (naming ``auv-ppsmc recover``)
    is raised. A bag its recorder did not close is read as it is, with a note."""
    from auv_ppsmc.ros.bag import BagNeedsRecovery, BagReader, recover
    try:
        reader = BagReader(bag)
    except BagNeedsRecovery as err:
        if not (repair or _confirm(f'auv-ppsmc: {err}\nrepair it now? [y/N] ')):
            raise BagNeedsRecovery(err.bag, f'{err} (or add --recover)') from None
        print(f'{bag}: {recover(bag)} messages recovered', file=sys.stderr)
        reader = BagReader(bag)
    if not reader.indexed:
        print(f'note: {bag} was not closed by its recorder (killed?): {reader.message_count} '
              f'messages as last flushed, read without index (auv-ppsmc recover {bag} adds '
              'it)', file=sys.stderr)
    return reader


def cmd_report(args):
    from auv_ppsmc.analysis import report
    from auv_ppsmc.analysis.bag_run import bag_metrics, read_run, settings_for_bag
    _readable_bag(args.bag, getattr(args, 'recover', False))
    paths = [config.resolve_config(p) for p in args.config]
    settings = settings_for_bag(args.bag, paths, args.set)
    data = read_run(args.bag, settings)
    m = bag_metrics(args.bag, settings, data)
    if args.json:
        _write_json(args.json, m)
    os.makedirs(args.out, exist_ok=True)
    name = m['controller']
    with _progress('report', unit='figure') as progress:
        path = report.write_report(
            args.out, {name: data}, {name: m},
            title=f'Report of {os.path.basename(os.path.abspath(args.bag))}',
            notes=[f'bag: {os.path.abspath(args.bag)}', f"{m['ticks']} control ticks recorded"],
            progress=progress)
    print('\n'.join(_summary_lines(m)))
    print(f'report: {path}')
    return 0


def cmd_recover(args):
    from auv_ppsmc.ros.bag import BagReader, recover
    count = recover(args.bag)
    topics = BagReader(args.bag).topics
    print(f'{args.bag}: {count} messages on {len(topics)} topics recovered; metadata.yaml '
          'rewritten')
    return 0


def cmd_replay(args):
    from auv_ppsmc.ros.replay import main_replay
    return main_replay(args.argv)


def build_parser():
    p = argparse.ArgumentParser(prog='auv-ppsmc', description=__doc__.split('\n\n')[0])
    sub = p.add_subparsers(dest='command', required=True)

    s = sub.add_parser('sim', help='one offline closed-loop run')
    _add_config_args(s)
    s.add_argument('--controller', choices=('ppsmc', 'smc', 'asofntsmc'))
    s.add_argument('--duration', type=float, help='seconds (default: duration_s)')
    s.add_argument('--json', help='write the metrics JSON here')
    s.add_argument('--out', help='write every recorded array here (.npz)')
    s.add_argument('--quiet', action='store_true')
    s.set_defaults(func=cmd_sim)

    c = sub.add_parser('compare', help='the three controllers, report and figures')
    _add_config_args(c)
    c.add_argument('--controllers', default='ppsmc,smc,asofntsmc')
    c.add_argument('--duration', type=float)
    c.add_argument('--out', default='runs/compare', help='output folder')
    c.set_defaults(func=cmd_compare)

    m = sub.add_parser('montecarlo', help='initial conditions far outside the funnels')
    _add_config_args(m)
    m.add_argument('--runs', type=int, default=100)
    m.add_argument('--seed', type=int, default=1)
    m.add_argument('--position-spread', type=float, default=5.0, help='m, uniform +-')
    m.add_argument('--angle-spread', type=float, default=1.0, help='rad, uniform +-')
    m.add_argument('--chunk', type=int, default=250, help='runs per batch')
    m.add_argument('--json')
    m.add_argument('--out', help='folder for the histogram (with --scheduler also the '
                   'stored batches: the same command resumes an interrupted study)')
    _add_scheduler_args(m)
    m.set_defaults(func=cmd_montecarlo)

    t = sub.add_parser('tune', help='search the PP-SMC and observer gains with Optuna '
                       '(cluster extra); writes a parameter file and a report')
    _add_config_args(t)
    t.add_argument('--trials', type=int, required=True,
                   help='finished trials the study should have (a resumed study counts '
                        'the ones it has)')
    t.add_argument('--objective', choices=('energy', 'tv'), default='energy',
                   help='minimise the mean energy_l1 or the mean thrust total variation')
    t.add_argument('--runs', type=int, default=16, help='runs per uncertainty corner')
    t.add_argument('--seed', type=int, default=1, help='seed of the scoring batch')
    t.add_argument('--position-spread', type=float, default=2.0, help='m, uniform +-')
    t.add_argument('--angle-spread', type=float, default=1.0, help='rad, uniform +-')
    t.add_argument('--duration', type=float, help='seconds (default: duration_s)')
    t.add_argument('--chunk', type=int, default=16, help='runs per task')
    t.add_argument('--stability-margin', type=float, default=0.0, metavar='M',
                   help='a candidate passes the sampled-data check when every radius is '
                        '<= 1 - M (default 0: the check as it is)')
    t.add_argument('--confirm', type=int, default=5, metavar='K',
                   help='simulate the K best feasible trials (and the start) again on a '
                        'confirmation batch; the best must hold its funnels there too '
                        '(default 5, 0 = off)')
    t.add_argument('--confirm-runs', type=int, help='confirmation runs per corner (default '
                   '2 x --runs; seed + 2)')
    t.add_argument('--holdout-seed', type=int, help='seed of the held-out batch (default '
                   'seed + 1)')
    t.add_argument('--holdout-runs', type=int, help='held-out runs per corner (default --runs)')
    t.add_argument('--sampler', choices=('tpe', 'nsga2', 'random'), default='tpe')
    t.add_argument('--parallel', type=int, help='trials evaluated at once (default: the '
                   'worker threads, 1 in this process)')
    t.add_argument('--out', default='runs/tune', help='output folder (default runs/tune)')
    t.add_argument('--storage', help='Optuna storage: a journal file (default OUT/'
                   'study.journal) or a database URL (sqlite:///tune.db)')
    t.add_argument('--study-name', default='tune')
    _add_scheduler_args(t)
    t.set_defaults(func=cmd_tune)

    k = sub.add_parser('check', help='sampled-data stability check of a configuration')
    _add_config_args(k)
    k.add_argument('--controller', choices=('ppsmc', 'smc', 'asofntsmc'))
    k.add_argument('--delay-ticks', type=int, default=None,
                   help='loop delay in ticks (default: the sensor model\'s latency)')
    k.set_defaults(func=cmd_check)

    la = sub.add_parser('launch', help='run the six-process node graph, record it, report')
    _add_config_args(la)
    la.add_argument('--duration', type=float, help='seconds (default: duration_s)')
    la.add_argument('--bag', help='rosbag2 folder to write (default: a new temporary folder)')
    la.add_argument('--real-time', action='store_true',
                    help='wall-clock 100 Hz instead of lock-step simulated time')
    la.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID (default: random 1..101)')
    la.add_argument('--respawn', action='append', default=[], metavar='NODE',
                    choices=('reference', 'observer', 'controller', 'allocator'),
                    help='restart this node (same command line) if it exits during the run; '
                         'may be given more than once; meant for --real-time')
    la.add_argument('--respawn-delay', type=float, default=1.0, metavar='S',
                    help='seconds before a respawn (default 1)')
    la.add_argument('--compose', action='store_true',
                    help='the six nodes in one process on one executor (ROS 2 composition): '
                         'a faster lock-step simulation; not with --respawn')
    la.add_argument('--stale-timeout-periods', type=float, metavar='N',
                    help='every node: the grace time in periods (real time): an input late '
                         'or missing for less is bridged, past it thrust goes to zero (default '
                         '20, > 0)')
    la.add_argument('--late-timeout-periods', type=float, metavar='N',
                    help='every node: skip an input stamped more than N periods before the '
                         "node's clock (real time; default 20: the grace time, 0 = off)")
    la.add_argument('--realtime-priority', type=int, default=50, metavar='P',
                    help='--real-time: SCHED_FIFO priority (and locked memory) of plant_sim, '
                         'observer, controller and allocator where the system permits (default '
                         '50; 0 = off)')
    la.add_argument('--no-realtime-priority', action='store_true',
                    help='--real-time: leave every node on the normal scheduler')
    la.add_argument('--cpu-latency-us', type=int, default=0, metavar='US',
                    help='--real-time: while the control chain runs, ask that no CPU take '
                         'longer than US to wake from idle (/dev/cpu_dma_latency, where '
                         'permitted; default 0: idle CPUs poll, which costs power; -1 = no '
                         'request)')
    la.add_argument('--analysis-period-ticks', type=int, metavar='N',
                    help='--real-time: publish the analysis topics (sliding, observer state, '
                         'saturation, true disturbance) every N ticks (default 10; 0 = never)')
    la.add_argument('--report-out', help='report folder (default: BAG/report)')
    la.add_argument('--no-report', action='store_true')
    la.set_defaults(func=cmd_launch)

    r = sub.add_parser('report', help='metrics table and figures of a recorded run (bag)')
    r.add_argument('bag', help='rosbag2 directory written by `auv-ppsmc launch`')
    r.add_argument('--out', required=True, help='output folder')
    r.add_argument('--json', help='write the metrics JSON (same schema as sim --json)')
    r.add_argument('--recover', action='store_true',
                   help='repair the bag first if a crash left it unreadable (as `auv-ppsmc '
                        'recover BAG`); without it a terminal asks')
    _add_config_args(r)
    r.set_defaults(func=cmd_report)

    rc = sub.add_parser('recover', help='make a bag whose recorder died (SIGKILL, power '
                        'loss) readable again: salvage every whole chunk, rewrite the summary '
                        'and metadata.yaml')
    rc.add_argument('bag', help='rosbag2 directory')
    rc.set_defaults(func=cmd_recover)

    p_replay = sub.add_parser('replay', add_help=False,
                              help='republish a bag at its recorded timing (with /clock)')
    p_replay.add_argument('argv', nargs=argparse.REMAINDER,
                          help='BAG [--rate R] [--topics T ...] [--no-clock] [--start-offset S]')
    p_replay.set_defaults(func=cmd_replay)

    f = sub.add_parser('config', help='print the complete parameter file of a configuration')
    _add_config_args(f)
    f.set_defaults(func=cmd_config)
    return p


def _expected_errors():
    """Errors that are the user's mistake (one line, exit 2), not the program's."""
    from auv_ppsmc.core.stability import UnstableConfiguration
    errors = [ConfigError, FileNotFoundError, UnstableConfiguration]
    try:
        from auv_ppsmc.ros.bag import BagError
        errors.append(BagError)
    except ImportError:          # ROS wheels absent: the offline commands still work
        pass
    return tuple(errors)


def _ros_environment():
    """Defaults a pip install needs (nothing sets them without `source /opt/ros/...`)."""
    if not os.environ.get('AMENT_PREFIX_PATH') and os.path.isdir(
            os.path.join(sys.prefix, 'share', 'ament_index')):
        os.environ['AMENT_PREFIX_PATH'] = sys.prefix
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ['replay']:          # its own parser (argparse's REMAINDER takes no --help)
        args = argparse.Namespace(func=cmd_replay, argv=argv[1:])
    else:
        args = build_parser().parse_args(argv)
    _ros_environment()
    try:
        return args.func(args)
    except _expected_errors() as exc:
        print(f'auv-ppsmc: {exc}', file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print('auv-ppsmc: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
