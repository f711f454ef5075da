"""Control quality of the real-time graph on this machine: the outcomes of the real-time issue.

For each configuration of ``--configs`` (``default``: config/default.yaml; ``vehicle``:
config/vehicle.yaml + config/sensors_typical.yaml; ``bluerov2``: config/bluerov2_heavy.yaml;
``bluerov2_sensors``: the same + config/sensors_bluerov2.yaml) and each load (``idle``;
``busy``: one competing busy-loop process at normal priority for the whole run), ``--runs``
real-time launches of ``--duration`` s with the recorder on
(``auv_ppsmc.ros.graph.launch(real_time=True)``, the launcher's defaults: SCHED_FIFO for the
control chain, its transport settings), each reported from its bag (``auv_ppsmc.analysis.bag_run``)
and its nodes' final ``/diagnostics``; ``--cpu-latency-us`` (default the launcher's, 0): the
CPU wake-up latency request, held by this script for the whole run and asked by the graph:

* funnels held on the true state, max |e| after T_a (per axis), energy, thrust variation;
* plant_sim ``missed_periods``, state-to-thrust ``latency_ms_p50/p99``, timer ``jitter_ms_p99``;
  controller ``resets`` (transient restarts) and ``stale_events``;
* the rate of ``/auv/thrusters/command`` over the scenario (as ``ros2 topic hz`` would count
  it, from the recorder's log times, the first and last second left out).

Then ``--restarts`` restart drills (``tooling.drills.restart_drill``: controller and
observer SIGKILLed and respawned): time back inside the final funnel width after the return.
The machine's floor is measured in the same run, under each load: a 100 Hz sleep loop, plain
and under SCHED_FIFO (its jitter). Writes ``--json`` and prints a markdown summary. About
30 min with the defaults. Usage::

    python bench/realtime_outcomes.py [--runs 5] [--duration 45] [--restarts 3]
        [--json bench/results/realtime_outcomes.json]
"""

import argparse
from contextlib import contextmanager
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'test'))            # the test tooling
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)    # the wheels' message definitions

CONFIGS = {
    'default': [str(REPO / 'config' / 'default.yaml')],
    'vehicle': [str(REPO / 'config' / 'vehicle.yaml'),
                str(REPO / 'config' / 'sensors_typical.yaml')],
    'bluerov2': [str(REPO / 'config' / 'bluerov2_heavy.yaml')],
    'bluerov2_sensors': [str(REPO / 'config' / 'bluerov2_heavy.yaml'),
                         str(REPO / 'config' / 'sensors_bluerov2.yaml')],
}
AXES = ('x', 'y', 'z', 'roll', 'pitch', 'yaw')


@contextmanager
def load(kind):
    """``busy``: one busy-loop process at normal priority while the block runs."""
    proc = None
    if kind == 'busy':
        proc = subprocess.Popen([sys.executable, '-c', 'while True: pass'])
    try:
        yield
    finally:
        if proc is not None:
            proc.kill()
            proc.wait()


def sleep_loop(seconds, fifo, rate=100.0):
    """Jitter p99 / max (ms) of a 100 Hz sleep loop in a child process (SCHED_FIFO 50 or not)."""
    code = (
        'import os, time, json\n'
        f'fifo = {bool(fifo)}\n'
        'if fifo:\n'
        '    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))\n'
        f'n, p = int({seconds} * {rate}), 1.0 / {rate}\n'
        't, s = time.monotonic(), []\n'
        'for _ in range(n):\n'
        '    t += p\n'
        '    time.sleep(max(0.0, t - time.monotonic()))\n'
        '    s.append(time.monotonic() - t)\n'
        's.sort()\n'
        'print(json.dumps({"p99": s[int(0.99 * n)] * 1e3, "max": s[-1] * 1e3}))\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout
    return json.loads(out)


def thrust_rate(bag, skip_s=1.0):
    """Messages per second on /auv/thrusters/command between the first and the last state,
    the first and last ``skip_s`` left out (the start-up's and the end's watchdog zeros)."""
    from auv_ppsmc.ros.bag import BagReader
    reader = BagReader(bag)
    poses = [log for _, _, _, log in reader.messages(['/auv/pose'])]
    thrust = np.array([log for _, _, _, log in reader.messages(['/auv/thrusters/command'])])
    lo, hi = poses[0] + skip_s * 1e9, poses[-1] - skip_s * 1e9
    inside = thrust[(thrust >= lo) & (thrust < hi)]
    return float(len(inside) / ((hi - lo) * 1e-9))


def first_command_ms(bag):
    """How long after the first state the first wrench command was recorded (ms): the
    start-up's dead time, while the vehicle drifts without thrust."""
    from auv_ppsmc.ros.bag import BagReader
    reader = BagReader(bag)
    first = {}
    for topic, _, _, log in reader.messages(['/auv/pose', '/auv/wrench_command']):
        first.setdefault(topic, log)
        if len(first) == 2:
            break
    return (first['/auv/wrench_command'] - first['/auv/pose']) * 1e-6


def _value(statuses, node, key):
    try:
        return float(statuses.get(node, {}).get('values', {})[key])
    except (KeyError, ValueError):
        return None


def one_run(paths, duration, work, cpu_latency_us=None):
    from auv_ppsmc.analysis.bag_run import bag_metrics, settings_for_bag
    from auv_ppsmc.ros import graph
    options = {} if cpu_latency_us is None else {'cpu_latency_us': cpu_latency_us}
    result = graph.launch(paths, duration=duration, bag_dir=work / 'bag', run_dir=work / 'run',
                          real_time=True, report=False, **options)
    out = {'exit_status': result.exit_status, 'ticks': result.ticks, 'reason': result.reason}
    if result.exit_status != 0:
        return out
    settings = settings_for_bag(str(work / 'bag'))
    m = bag_metrics(str(work / 'bag'), settings)
    s = result.statuses
    out.update({
        'funnels_held': m['funnels_held'],
        'max_abs_error_after_Ta': m['max_abs_error_after_Ta'],
        'energy_l1': m['energy_l1'], 'thrust_total_variation': m['thrust_total_variation'],
        'missed_periods': _value(s, 'plant_sim', 'missed_periods') or 0.0,
        'latency_ms_p50': _value(s, 'plant_sim', 'latency_ms_p50'),
        'latency_ms_p99': _value(s, 'plant_sim', 'latency_ms_p99'),
        'jitter_ms_p99': _value(s, 'plant_sim', 'jitter_ms_p99'),
        'resets': _value(s, 'controller', 'resets'),
        'stale_events': _value(s, 'controller', 'stale_events') or 0.0,
        'realtime_priority': _value(s, 'controller', 'realtime_priority'),
        'cpu_latency_us': _value(s, 'controller', 'cpu_latency_us'),
        'thrust_rate_hz': thrust_rate(str(work / 'bag')),
        'first_command_ms': first_command_ms(str(work / 'bag')),
    })
    return out


def summary(runs):
    ok = [r for r in runs if r.get('exit_status') == 0]
    if not ok:
        return {'runs': len(runs), 'completed': 0}
    worst = {a: max((r['max_abs_error_after_Ta'][a] for r in ok
                     if r['max_abs_error_after_Ta'][a] is not None), default=None)
             for a in AXES}
    return {
        'runs': len(runs), 'completed': len(ok),
        'funnels_held': sum(bool(r['funnels_held']) for r in ok),
        'max_abs_error_after_Ta_worst': worst,
        'missed_periods_max': max(r['missed_periods'] for r in ok),
        'resets_max': max(r['resets'] or 0 for r in ok),
        'stale_events_max': max(r['stale_events'] or 0 for r in ok),
        'latency_ms_p50_max': max(r['latency_ms_p50'] for r in ok),
        'latency_ms_p99_max': max(r['latency_ms_p99'] for r in ok),
        'jitter_ms_p99_max': max(r['jitter_ms_p99'] for r in ok),
        'thrust_rate_hz_min': min(r['thrust_rate_hz'] for r in ok),
        'first_command_ms_max': max(r['first_command_ms'] for r in ok),
        'energy_l1_range': [min(r['energy_l1'] for r in ok), max(r['energy_l1'] for r in ok)],
    }


def _worst(s, axes):
    values = [s['max_abs_error_after_Ta_worst'][a] for a in axes]
    return 'n/a' if None in values else f'{max(values):.2g}'


def markdown(results):
    rows = ['| configuration | load | funnels held | worst max abs e after T_a (m / rad) | '
            'missed periods (max) | resets (max) | stale events (max) | '
            'latency p50 / p99 (worst run, ms) | jitter p99 (ms) | thrust rate (min, Hz) | '
            'first command after the first state (max, ms) | '
            'sleep-loop floor p99 plain / FIFO (ms) |', '|---' * 12 + '|']
    for key, block in results['cases'].items():
        config, kind = key.split('/')
        s = block['summary']
        floor = results['floor'][kind]
        if not s.get('completed'):
            rows.append(f'| {config} | {kind} | 0 of {s["runs"]} completed |' + ' |' * 9)
            continue
        rows.append(
            f'| {config} | {kind} | {s["funnels_held"]} of {s["runs"]} | '
            f'{_worst(s, AXES[:3])} / {_worst(s, AXES[3:])} | '
            f'{s["missed_periods_max"]:g} | {s["resets_max"]:g} | {s["stale_events_max"]:g} | '
            f'{s["latency_ms_p50_max"]:.2f} / {s["latency_ms_p99_max"]:.2f} | '
            f'{s["jitter_ms_p99_max"]:.3f} | {s["thrust_rate_hz_min"]:.2f} | '
            f'{s["first_command_ms_max"]:.1f} | '
            f'{floor["plain"]["p99"]:.3f} / {floor["fifo"]["p99"]:.3f} |')
    latency = results.get('cpu_latency_us')
    if latency is not None:
        rows.append('\nCPU wake-up latency asked for the whole run: '
                    + (f'{latency} us' if latency >= 0 else 'none'))
    for i, r in enumerate(results.get('restarts', [])):
        parts = [f'{n}: back inside sigma_a {r[n]["inside_sigma_after_return_s"]} s after '
                 f'its return (T_a {r[n]["t_a_s"]} s), commands again '
                 f'{r[n]["commands_again_after_s"]} s after the kill'
                 for n in ('controller', 'observer') if n in r]
        rows.append(f'\nrestart drill {i + 1}: ' + '; '.join(parts))
    return '\n'.join(rows)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=5)
    parser.add_argument('--duration', type=float, default=45.0)
    parser.add_argument('--restarts', type=int, default=3)
    parser.add_argument('--configs', default='default,vehicle')
    parser.add_argument('--loads', default='idle,busy')
    parser.add_argument('--cpu-latency-us', type=int, default=None, metavar='US',
                        help='the CPU wake-up latency asked for the whole run (the sleep-loop '
                             "floor and the graph alike; default: the launcher's, 0; -1: none)")
    parser.add_argument('--json')
    args = parser.parse_args(argv)
    from auv_ppsmc.ros.graph import CPU_LATENCY_US
    from auv_ppsmc.ros.node_util import CpuLatencyRequest
    latency = CPU_LATENCY_US if args.cpu_latency_us is None else args.cpu_latency_us
    held = CpuLatencyRequest(latency)             # the same machine setting for every run
    if held.problem:
        print(f'realtime_outcomes: {held.problem}', file=sys.stderr)
    work = Path(tempfile.mkdtemp(prefix='realtime_outcomes_'))
    results = {'date': time.strftime('%Y-%m-%d %H:%M'), 'cpus': os.cpu_count(),
               'load_avg_before': os.getloadavg(),
               'cpu_latency_us': latency if held.held else -1, 'floor': {}, 'cases': {}}
    loads = args.loads.split(',')
    for kind in loads:
        with load(kind):
            results['floor'][kind] = {'plain': sleep_loop(10, False), 'fifo': sleep_loop(10, True)}
    for config in args.configs.split(','):
        for kind in loads:
            runs = []
            for i in range(args.runs):
                with load(kind):
                    r = one_run(CONFIGS[config], args.duration, work / f'{config}_{kind}_{i}',
                                latency)
                print(json.dumps({'case': f'{config}/{kind}', 'run': i, **r}), flush=True)
                runs.append(r)
            results['cases'][f'{config}/{kind}'] = {'runs': runs, 'summary': summary(runs)}
    if args.restarts:
        from auv_ppsmc.ros import graph
        from tooling.drills import restart_drill
        lo, hi = graph.domain_range()
        results['restarts'] = []
        for i in range(args.restarts):
            _, report = restart_drill(CONFIGS['default'][0], work / f'restart_{i}',
                                      lo + (os.getpid() + i) % (hi - lo + 1))
            print(json.dumps({'restart': i, **report}), flush=True)
            results['restarts'].append(report)
    results['load_avg_after'] = os.getloadavg()
    text = markdown(results)
    print(text)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2, default=str) + '\n')
        Path(args.json).with_suffix('.md').write_text(text + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
