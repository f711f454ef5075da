"""CPU, latency and jitter of the real-time node graph, beside the machine's floor, in one run.

Measures, in this order and in the same run of this script:

1. the floor: a plain 100 Hz ``time.sleep`` loop (jitter), and the no-op rclpy chain of the
   graph's shape (``bench/noop_chain.py``: six processes, the same topics, message types, QoS
   and triggers, no work), one or more variants (``--floor``; ``lean-bytes-poll-fifo``: the
   product's choices and its SCHED_FIFO chain), on the product's real-time transports
   (auv_ppsmc.ros.transport: loopback UDP; ``--floor-default-transport``: Fast DDS's with
   localhost discovery, shared memory; docs/realtime.md);
2. the product: ``auv_ppsmc.ros.graph.launch(..., real_time=True)`` on ``--config``.

For each: CPU per tick of every process after start-up (``/proc/<pid>/stat`` sampled
``--warmup`` s after the first tick and again ``--window`` s later, divided by the ticks of the
window), messages published and taken per tick, state-to-thrust latency and the 100 Hz timer's
jitter at plant_sim; for the product also each node's own latency (its input's stamp to its
output, from its final ``/diagnostics``: ``latency_ms_p50`` ...), i.e. the latency per hop.
Prints a markdown table; ``--json FILE`` writes every number.

Usage::

    python bench/bench_realtime.py [--config config/default.yaml] [--window 20] [--json f]
    python bench/bench_realtime.py --config config/vehicle.yaml \
        --config config/sensors_typical.yaml --floor lean-bytes-poll-fifo-estimator
    python bench/bench_realtime.py --floor full-objects --floor lean-bytes --skip-product
    python bench/bench_realtime.py --skip-floor --skip-product --beside-tree /tmp/wt_old \
        --window 12 --windows 4          # A/B against another commit, in the same windows

``--beside-tree DIR`` runs DIR's product (compile its kernels first: ``python -m
auv_ppsmc.core.warm`` there) and this tree's at the same time on their own domains.
``--cpu-latency-us`` (default 0, the launcher's): the CPU wake-up latency request, held by
this script for the whole run, so that the floor and the product run on the same setting.
"""

import argparse
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'test'))            # the test tooling

from auv_ppsmc.nodes.recorder import DEFAULT_POLL_PERIOD  # noqa: E402
from auv_ppsmc.ros import graph  # noqa: E402
from auv_ppsmc.ros.node_util import CpuLatencyRequest  # noqa: E402
from auv_ppsmc.ros.transport import realtime_environment  # noqa: E402
from tooling.procs import pids_with, plant_started  # noqa: E402
from bench_graph import sleep_loop_jitter  # noqa: E402 (bench/ is the script's folder)

NOOP = str(REPO / 'bench' / 'noop_chain.py')
ROLE_ORDER = ('recorder', 'reference', 'observer', 'controller', 'allocator', 'plant_sim')
#: Floor variants: name -> noop_chain options.
FLOORS = {
    'full-objects-spin': ['--topics', 'full', '--io', 'objects', '--recorder', 'spin'],
    'full-bytes-events': ['--topics', 'full', '--io', 'bytes', '--recorder', 'events'],
    'lean-bytes-events': ['--topics', 'lean', '--io', 'bytes', '--recorder', 'events'],
    'lean-bytes-poll': ['--topics', 'lean', '--io', 'bytes', '--recorder', 'poll',
                        '--poll-inputs'],
    'lean-bytes-poll-work100': ['--topics', 'lean', '--io', 'bytes', '--recorder', 'poll',
                                '--work-us', '100'],
    'lean-bytes-poll-timer': ['--topics', 'lean', '--io', 'bytes', '--recorder', 'poll',
                              '--extra', 'timer'],
    'lean-bytes-poll-reset': ['--topics', 'lean', '--io', 'bytes', '--recorder', 'poll',
                              '--extra', 'reset'],
    'lean-bytes-poll-fifo': ['--topics', 'lean', '--io', 'bytes', '--recorder', 'poll',
                             '--poll-inputs', '--priority', '50'],
}
#: The same with the state estimator's hop (the shape of config/vehicle.yaml).
FLOORS['lean-bytes-poll-estimator'] = FLOORS['lean-bytes-poll'] + ['--estimator']
FLOORS['lean-bytes-poll-fifo-estimator'] = FLOORS['lean-bytes-poll-fifo'] + ['--estimator']


def percentiles(samples_ns, target_ns=None):
    """p50, p99, max (ms) of samples (ns), or of |sample - target|."""
    a = np.asarray(samples_ns, float)
    if target_ns is not None:
        a = np.abs(a - target_ns)
    if not a.size:
        return {'p50': None, 'p99': None, 'max': None}
    a = a * 1e-6
    return {'p50': float(np.percentile(a, 50)), 'p99': float(np.percentile(a, 99)),
            'max': float(a.max())}


def cpu_sample(pids):
    return {name: graph.cpu_seconds(pid) for name, pid in pids.items()}


def thread_cpu(pid):
    """{thread group: CPU s} of a running process: ``main`` (the thread whose id is the
    process's), else the thread's name without its digits (``dds.udp.7410`` -> ``dds.udp``)."""
    out = {}
    try:
        tasks = list(Path(f'/proc/{pid}/task').iterdir())
    except OSError:
        return out
    tick = os.sysconf('SC_CLK_TCK')
    for task in tasks:
        try:
            stat = (task / 'stat').read_text()
        except OSError:
            continue
        comm = stat[stat.index('(') + 1:stat.rindex(')')]
        fields = stat.rsplit(')', 1)[1].split()
        group = 'main' if task.name == str(pid) else comm.rstrip('0123456789').rstrip('.')
        out[group] = out.get(group, 0.0) + (int(fields[11]) + int(fields[12])) / tick
    return out


def threads_sample(pids):
    return {name: thread_cpu(pid) for name, pid in pids.items()}


def threads_per_tick(before, after, ticks):
    """{process: {thread group: ms of CPU per tick}} over a window of ``ticks`` ticks."""
    out = {}
    for name, groups in after.items():
        old = before.get(name, {})
        out[name] = {g: (v - old.get(g, 0.0)) / ticks * 1e3 for g, v in sorted(groups.items())}
    return out


def cpu_per_tick(before, after, ticks):
    """{name: ms of CPU per tick} over a window of ``ticks`` ticks, plus the total."""
    out = {n: (after[n] - before[n]) / ticks * 1e3 for n in before
           if before[n] is not None and after.get(n) is not None}
    out['total'] = sum(out.values())
    return out


def environment(domain, transport=True):
    """The floor's environment: domain ``domain``; with ``transport`` the product's real-time
    Fast DDS transports (auv_ppsmc.ros.transport: loopback UDP), else Fast DDS's with
    localhost discovery (shared memory and loopback UDP)."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if transport:
        env.update(realtime_environment(env, tempfile.gettempdir()))
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    return env


def start_floor(options, domain, rate=100.0, transport=True):
    """The six processes of the no-op chain with ``options`` (recorder first); ``transport``
    as :func:`environment`."""
    env = environment(domain, transport)
    procs = {}
    for role in ROLE_ORDER:
        procs[role] = subprocess.Popen(
            [sys.executable, NOOP, role, '--rate', str(rate),
             '--poll-period', str(DEFAULT_POLL_PERIOD)] + options,
            env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        time.sleep(0.3)
    return procs


def stop_floor(procs):
    """SIGINT each role (plant_sim first); their counters."""
    counters = {}
    for role in reversed(ROLE_ORDER):
        proc = procs.get(role)
        if proc is None:
            continue
        proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=15)
            counters[role] = json.loads(out.strip().splitlines()[-1])
        except (subprocess.TimeoutExpired, ValueError, IndexError):
            proc.kill()
            proc.communicate()
    return counters


def floor_summary(options, before, after, seconds, counters, rate=100.0):
    plant = counters.get('plant_sim', {})
    n = max(plant.get('ticks', 0), 1)
    return {
        'options': options,
        'cpu_ms_per_tick': cpu_per_tick(before, after, seconds * rate),
        'published_per_tick': sum(c['published'] for c in counters.values()) / n,
        'taken_per_tick': sum(c['taken'] for c in counters.values()) / n,
        'latency_ms': percentiles(plant.get('latency_ns', [])),
        'jitter_ms': percentiles(plant.get('period_ns', []), 1e9 / rate),
    }


def run_floor(options, warmup, window, domain, rate=100.0, transport=True):
    """The no-op chain with ``options``: CPU per tick per role, messages, latency, jitter."""
    procs = start_floor(options, domain, rate, transport)
    try:
        time.sleep(warmup)
        pids = {r: p.pid for r, p in procs.items()}
        before, t0 = cpu_sample(pids), time.monotonic()
        time.sleep(window)
        after, t1 = cpu_sample(pids), time.monotonic()
    finally:
        counters = stop_floor(procs)
    return floor_summary(options, before, after, t1 - t0, counters, rate)


def final_values(result):
    return {name: status.get('values', {}) for name, status in result.statuses.items()}


def _float(values, key):
    try:
        return float(values[key])
    except (KeyError, ValueError, TypeError):
        return None


def run_product(config, warmup, window, work, overrides=(), launch_options=None,
                beside=None, windows=1, threads=False):
    """One real-time launch of the graph: CPU per tick per node after start-up, messages per
    tick, per-node latency, plant_sim's latency and jitter. ``beside``: {name: pid} of other
    processes (the floor running at the same time) sampled in the same ``windows`` windows of
    ``window`` s each; ``threads``: also per thread group of each process (:func:`thread_cpu`)."""
    duration = warmup + windows * window + 2.0
    run_dir = Path(work) / 'product'
    box = {}
    samples = []

    def sampler():
        deadline = time.monotonic() + 300
        while not plant_started(run_dir) and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(warmup)
        pids = {}
        for pid in pids_with(str(run_dir), '-m', 'auv_ppsmc.'):
            cmd = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
            module = next((c.decode() for c in cmd if c.startswith(b'auv_ppsmc.')), '')
            pids[module.rsplit('.', 1)[-1]] = pid
        others = dict(beside or {})
        for _ in range(windows):
            per0 = threads_sample({**pids, **{'beside ' + k: v for k, v in others.items()}}) \
                if threads else None
            before, other0, t0 = cpu_sample(pids), cpu_sample(others), time.monotonic()
            time.sleep(window)
            after, other1, seconds = cpu_sample(pids), cpu_sample(others), time.monotonic() - t0
            per1 = threads_sample({**pids, **{'beside ' + k: v for k, v in others.items()}}) \
                if threads else None
            samples.append((before, after, other0, other1, seconds, per0, per1))

    thread = threading.Thread(target=sampler, daemon=True)
    thread.start()
    box['result'] = graph.launch(list(config), list(overrides), duration=duration,
                                 bag_dir=Path(work) / 'bag', run_dir=run_dir, real_time=True,
                                 report=False, **(launch_options or {}))
    thread.join(timeout=5)
    result = box['result']
    values = final_values(result)
    out = {'exit_status': result.exit_status, 'reason': result.reason,
           'return_codes': dict(result.return_codes), 'ticks': result.ticks, 'nodes': {},
           'windows': []}
    for before, after, other0, other1, seconds, per0, per1 in samples:
        window_out = {'seconds': seconds,
                      'cpu_ms_per_tick': cpu_per_tick(before, after, seconds * 100.0)}
        if per0 is not None:
            window_out['threads_ms_per_tick'] = threads_per_tick(per0, per1, seconds * 100.0)
        if beside:
            window_out['beside_cpu_ms_per_tick'] = cpu_per_tick(other0, other1, seconds * 100.0)
            window_out['ratio'] = (window_out['cpu_ms_per_tick']['total']
                                   / window_out['beside_cpu_ms_per_tick']['total'])
        out['windows'].append(window_out)
    if samples:
        out['cpu_ms_per_tick'] = out['windows'][0]['cpu_ms_per_tick']
    published = taken = 0
    for name, v in values.items():
        pub = sum(int(x) for k, x in v.items() if k.startswith('published.'))
        rec = sum(int(x) for k, x in v.items() if k.startswith('received.'))
        published, taken = published + pub, taken + rec
        out['nodes'][name] = {k: _float(v, k) for k in (
            'latency_ms_p50', 'latency_ms_p99', 'latency_ms_max', 'jitter_ms_p99',
            'jitter_ms_max', 'missed_periods', 'resets', 'stale_events')
            if _float(v, k) is not None}
    n = max(result.ticks, 1)
    out['published_per_tick'] = published / n
    out['taken_per_tick_by_nodes'] = taken / n
    out['bag'] = result.bag_path
    return out


def run_side_by_side(config, options, warmup, window, windows, work, domain, overrides=(),
                     transport=True, threads=False, launch_options=None):
    """The floor (the no-op chain with ``options``) and the product at the same time, on their
    own domains, sampled in the same windows: the same machine state for both, whatever the
    machine does meanwhile. Returns the product's result with a ratio per window."""
    procs = start_floor(options, domain, transport=transport)
    try:
        time.sleep(2.0)
        product = run_product(config, warmup, window, work, overrides,
                              beside={r: p.pid for r, p in procs.items()}, windows=windows,
                              threads=threads, launch_options=launch_options)
    finally:
        counters = stop_floor(procs)
    product['floor_options'] = options
    product['floor_published_per_tick'] = sum(c['published'] for c in counters.values()) / max(
        counters.get('plant_sim', {}).get('ticks', 1), 1)
    ratios = [w['ratio'] for w in product['windows'] if 'ratio' in w]
    product['ratio_median'] = float(np.median(ratios)) if ratios else None
    return product


def descendants(pid):
    """PIDs of every process below ``pid`` (Linux /proc)."""
    children = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / 'stat').read_text()
            except OSError:
                continue
            ppid = int(stat.rsplit(')', 1)[1].split()[1])
            children.setdefault(ppid, []).append(int(entry.name))
    out, todo = [], [pid]
    while todo:
        kids = children.get(todo.pop(), [])
        out += kids
        todo += kids
    return out


def node_pids(launcher_pid):
    """{node: pid} of the graph launched by ``launcher_pid``."""
    pids = {}
    for pid in descendants(launcher_pid):
        try:
            cmd = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        module = next((c.decode() for c in cmd if c.startswith(b'auv_ppsmc.nodes.')), '')
        if module:
            pids[module.rsplit('.', 1)[-1]] = pid
    return pids


def run_beside_tree(tree, config, warmup, window, windows, work, domain, overrides=(),
                    threads=False, launch_options=None):
    """The product of another source tree ``tree`` (a worktree of another commit) launched in
    real time on its own domain, and this tree's product beside it, sampled in the same
    windows: an A/B of two commits in the same machine state. Ratio: this tree / ``tree``."""
    duration = 40.0 + warmup + windows * window
    cmd = [sys.executable, '-m', 'auv_ppsmc.cli', 'launch',
           *[a for c in config for a in ('--config', str(c))], '--real-time',
           '--duration', str(duration), '--bag', str(Path(work) / 'beside_bag'),
           '--domain-id', str(domain), '--no-report']
    for item in overrides:
        cmd += ['--set', item]
    env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()))
    Path(work).mkdir(parents=True, exist_ok=True)
    log = open(Path(work) / 'beside.log', 'w')
    launcher = subprocess.Popen(cmd, cwd=tree, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 300
        while (len(node_pids(launcher.pid)) < 6 or 'launch: running' not in
               (Path(work) / 'beside.log').read_text()) and time.monotonic() < deadline:
            time.sleep(0.2)                     # until its plant_sim ticks
        time.sleep(2.0)
        pids = node_pids(launcher.pid)
        product = run_product(config, warmup, window, work, overrides, beside=pids,
                              windows=windows, threads=threads, launch_options=launch_options)
    finally:
        graph.interrupt(launcher, timeout=30)
        log.close()
    product['beside_tree'] = str(tree)
    ratios = [w['ratio'] for w in product['windows'] if 'ratio' in w]
    product['ratio_median'] = float(np.median(ratios)) if ratios else None
    return product


def table(results):
    rows = ['| run | CPU ms/tick (total) | per process | published / taken per tick '
            '| latency p50 / p99 ms | jitter p99 ms |', '|---|---:|---|---|---|---|']
    for name, r in results.items():
        if name in ('sleep_loop',) or not isinstance(r, dict) or 'cpu_ms_per_tick' not in r:
            continue
        cpu = r['cpu_ms_per_tick']
        per = ', '.join(f'{k} {v:.2f}' for k, v in cpu.items() if k != 'total')
        if 'nodes' in r:
            plant = r['nodes'].get('plant_sim', {})
            lat = (plant.get('latency_ms_p50'), plant.get('latency_ms_p99'))
            jit = plant.get('jitter_ms_p99')
            msgs = f'{r["published_per_tick"]:.1f} / {r["taken_per_tick_by_nodes"]:.1f} + rec.'
        else:
            lat = (r['latency_ms']['p50'], r['latency_ms']['p99'])
            jit = r['jitter_ms']['p99']
            msgs = f'{r["published_per_tick"]:.1f} / {r["taken_per_tick"]:.1f}'
        fmt = lambda x: '-' if x is None else f'{x:.2f}'  # noqa: E731
        rows.append(f'| {name} | {cpu.get("total", float("nan")):.2f} | {per} | {msgs} | '
                    f'{fmt(lat[0])} / {fmt(lat[1])} | {fmt(jit)} |')
    s = results.get('sleep_loop')
    if s:
        rows.append(f'| plain 100 Hz sleep loop | - | - | - | - | {s["p99"]:.3f} '
                    f'(max {s["max"]:.3f}) |')
    return '\n'.join(rows)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--config', action='append',
                        help='parameter file (repeatable; default config/default.yaml)')
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    parser.add_argument('--warmup', type=float, default=5.0)
    parser.add_argument('--window', type=float, default=20.0)
    parser.add_argument('--floor', action='append', choices=sorted(FLOORS),
                        help='floor variants to run (default: every one)')
    parser.add_argument('--skip-floor', action='store_true')
    parser.add_argument('--skip-product', action='store_true')
    parser.add_argument('--sleep-loop', type=float, default=5.0, help='seconds (0: skip)')
    parser.add_argument('--realtime-priority', type=int, default=None,
                        help="the product's SCHED_FIFO priority (default: the launcher's)")
    parser.add_argument('--side-by-side', metavar='FLOOR', choices=sorted(FLOORS),
                        help='also run this floor and the product at the same time (their own '
                             'domains), sampled in the same windows: the CPU ratio per window')
    parser.add_argument('--windows', type=int, default=3,
                        help='windows of --side-by-side and --beside-tree')
    parser.add_argument('--beside-tree', metavar='DIR',
                        help="A/B: also run the product of the source tree DIR (e.g. a git "
                             "worktree of another commit) and this tree's at the same time, "
                             'sampled in the same windows: the CPU ratio this / DIR per window')
    parser.add_argument('--floor-default-transport', action='store_true',
                        help="the floor on Fast DDS's transports with localhost discovery "
                             "(shared memory), not the product's real-time loopback UDP")
    parser.add_argument('--threads', action='store_true',
                        help='--side-by-side and --beside-tree: also CPU per tick of each '
                             "process's thread groups (main, dds.udp, ...), both sides")
    parser.add_argument('--cpu-latency-us', type=int, default=graph.CPU_LATENCY_US,
                        metavar='US',
                        help='the CPU wake-up latency this script asks for the whole run '
                             '(sleep loop, floors and product alike) and the product asks '
                             "itself (default: the launcher's, 0; -1: no request)")
    parser.add_argument('--json', help='write the numbers here')
    args = parser.parse_args(argv)
    args.config = args.config or [str(REPO / 'config' / 'default.yaml')]
    held = CpuLatencyRequest(args.cpu_latency_us)     # the same machine setting for every run
    if held.problem:
        print(f'bench_realtime: {held.problem}', file=sys.stderr)
    results_transport = 'default' if args.floor_default_transport else 'loopback-udp'
    lo, hi = graph.domain_range()
    domain = lo + os.getpid() % (hi - lo + 1)
    work = tempfile.mkdtemp(prefix='bench_realtime_')
    results = {'machine': {'load_avg': os.getloadavg(), 'cpus': os.cpu_count(),
                           'cpu_latency_us': args.cpu_latency_us if held.held else -1},
               'floor_transport': results_transport}
    options = {'cpu_latency_us': args.cpu_latency_us}
    if args.realtime_priority is not None:
        options['realtime_priority'] = args.realtime_priority
    if args.sleep_loop > 0:
        results['sleep_loop'] = sleep_loop_jitter(args.sleep_loop)
    if not args.skip_floor:
        for name in args.floor or FLOORS:
            results[f'floor {name}'] = run_floor(FLOORS[name], args.warmup, args.window, domain,
                                                 transport=not args.floor_default_transport)
    if not args.skip_product:
        results['product'] = run_product(args.config, args.warmup, args.window, work, args.set,
                                         launch_options=options)
    if args.side_by_side:
        results['side_by_side'] = run_side_by_side(
            args.config, FLOORS[args.side_by_side], args.warmup, args.window, args.windows,
            Path(work) / 'side', domain + 1 if domain + 1 <= hi else lo, args.set,
            transport=not args.floor_default_transport, threads=args.threads,
            launch_options=options)
    if args.beside_tree:
        results['beside_tree'] = run_beside_tree(
            args.beside_tree, args.config, args.warmup, args.window, args.windows,
            Path(work) / 'ab', domain + 2 if domain + 2 <= hi else lo, args.set,
            threads=args.threads, launch_options=options)
    results['machine']['load_avg_after'] = os.getloadavg()
    print(table(results))
    side = results.get('side_by_side')
    if side:
        for i, w in enumerate(side['windows']):
            print(f'side by side, window {i + 1}: product {w["cpu_ms_per_tick"]["total"]:.2f}, '
                  f'floor {w["beside_cpu_ms_per_tick"]["total"]:.2f} ms/tick: ratio '
                  f'{w["ratio"]:.2f}')
    for key in ('side_by_side', 'beside_tree'):
        for i, w in enumerate((results.get(key) or {}).get('windows', [])):
            for proc, groups in w.get('threads_ms_per_tick', {}).items():
                print(f'{key} window {i + 1} threads, {proc}: '
                      + ', '.join(f'{g} {v:.3f}' for g, v in groups.items() if v > 0))
    ab = results.get('beside_tree')
    if ab:
        for i, w in enumerate(ab['windows']):
            per = ', '.join(f'{k} {v:.2f}/{w["beside_cpu_ms_per_tick"].get(k, 0):.2f}'
                            for k, v in w['cpu_ms_per_tick'].items() if k != 'total')
            print(f'A/B, window {i + 1}: this tree {w["cpu_ms_per_tick"]["total"]:.2f}, '
                  f'{ab["beside_tree"]} {w["beside_cpu_ms_per_tick"]["total"]:.2f} ms/tick: '
                  f'ratio {w["ratio"]:.3f} ({per})')
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2, default=str) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
