"""Python per tick of each node, in one process, without the middleware's delivery.

Each node of the real-time graph (``config/default.yaml``'s defaults, ``use_sim_time`` false) is
made on its own context and fed one tick's inputs by calling its subscriptions' raw callbacks
with the CDR bytes the graph would carry (from an offline run of the scenario, stamped now);
plant_sim's 100 Hz timer callback is called directly. Per node: CPU per tick (``process_time``)
hot (ticks back to back; each tick's input bytes are built between ticks, off the clock) and
paced (one tick every 10 ms, as live: the caches go cold between ticks), and with ``--profile``
the top functions of a cProfile of the paced ticks. Publishing has no subscriber here, so what
the middleware adds per message is not in it (``bench/noop_chain.py`` measures that floor).

``--bytecodes``: instead, the Python bytecodes executed and Python calls made per tick
(``sys.settrace`` opcode events over every third of 600 ticks paced at 100 Hz and stamped on
its grid; a count, not a time, so that it does not drift with this VM's speed), per
node and per function, and the recorder's per poll of 100 messages (ten topics of ten, its
subscriptions fed in-process through stand-in ``take``s). The harness's own ``one_tick`` is
counted too (~150-200 per tick), and its stand-in ``take`` in the recorder's count.

Usage::

    python bench/bench_node_ticks.py [--ticks 1000] [--nodes controller,observer]
        [--config vehicle --config sensors_typical] [--profile 15]
        [--cpu-latency-us 0] [--json bench/results/node_ticks.json]
    python bench/bench_node_ticks.py --bytecodes [--nodes ...,recorder]

``--config`` (repeatable, default ``default``): the parameter files the nodes get (as
``--params-file``) and the offline run uses; with the estimator on, the controller takes the
observer's ``/auv/state_estimate/*`` instead of the measured state.
"""

import argparse
import cProfile
from contextlib import contextmanager
import io
import json
from pathlib import Path
import pstats
import sys
import time

import numpy as np
import rclpy
from rclpy.parameter import Parameter

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from auv_ppsmc import config  # noqa: E402
from auv_ppsmc.core.simulate import simulate  # noqa: E402
from auv_ppsmc.nodes import node_class  # noqa: E402
from auv_ppsmc.ros.convert import array_bytes, pose_bytes, vec6_bytes  # noqa: E402
from auv_ppsmc.ros.node_util import CpuLatencyRequest  # noqa: E402
from auv_ppsmc.ros.topics import name  # noqa: E402

NODES = ('reference', 'observer', 'controller', 'allocator', 'plant_sim')


def scenario(paths):
    """Arrays of one offline run of the configuration files ``paths`` (100 Hz): the graph's
    per-tick data."""
    settings = config.load_settings(paths)
    run = simulate(settings, duration=12.0)
    d = {k: np.asarray(v)[:, 0] if np.ndim(v) == 3 else np.asarray(v) for k, v in run.data.items()}
    d['eta_d_ddot'] = np.gradient(d['eta_d_dot'], run.t, axis=0)
    return d


def inputs(d, k, stamp):
    """Topic name -> CDR bytes of tick k, stamped ``stamp`` (ns)."""
    return {
        name('pose'): pose_bytes(d['eta'][k], stamp),
        name('twist'): vec6_bytes(d['nu'][k], stamp),
        name('state_pose'): pose_bytes(d['eta'][k], stamp),
        name('state_twist'): vec6_bytes(d['nu'][k], stamp),
        name('reference_pose'): pose_bytes(d['eta_d'][k], stamp),
        name('reference_twist'): vec6_bytes(d['eta_d_dot'][k], stamp, 'map_ned'),
        name('reference_accel'): vec6_bytes(d['eta_d_ddot'][k], stamp, 'map_ned'),
        name('estimate'): vec6_bytes(np.nan_to_num(d['theta_hat'][k]), stamp),
        name('wrench_command'): vec6_bytes(d['tau'][k], stamp),
        name('wrench_achieved'): vec6_bytes(d['tau_applied'][k], stamp - 10_000_000),
        name('thrust'): array_bytes(np.nan_to_num(d['u'][k]), 'u'),
    }


def make(node_name, context):
    cls = node_class(node_name)
    overrides = [Parameter('use_sim_time', value=False)]
    node = cls(context=context, parameter_overrides=overrides)
    callbacks = {s.topic_name: s.callback for s in node.subscriptions}
    callbacks.update({s.topic_name: checked for s, checked in node._polled})  # as polled
    return node, callbacks


def one_tick(node_name, node, callbacks, data, state=('pose', 'twist')):
    """Deliver one tick's inputs ``data`` (from :func:`inputs`) to the node."""
    if node_name == 'plant_sim':
        callbacks[name('thrust')](data[name('thrust')])
        node.on_timer()
        return
    order = {'reference': ('pose',),
             'observer': ('wrench_achieved', 'pose', 'twist'),
             'controller': ('reference_pose', 'reference_twist', 'reference_accel', 'estimate',
                            *state),
             'allocator': ('wrench_command',)}[node_name]
    for key in order:
        callbacks[name(key)](data[name(key)])


@contextmanager
def started(node_name, paths):
    """(node, its callbacks, its state keys) on a context of its own, with ``paths`` as its
    parameter files; plant_sim begun."""
    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args'] + [
        a for path in paths for a in ('--params-file', path)])
    try:
        node, callbacks = make(node_name, context)
        estimated = node.get_parameter_or('estimator.enabled', None).value
        state = ('state_pose', 'state_twist') if estimated else ('pose', 'twist')
        if node_name == 'plant_sim':
            node.begin()
        yield node, callbacks, state
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def measure(node_name, d, ticks, profile, paths=()):
    with started(node_name, paths) as (node, callbacks, state):
        def tick(k):                                   # inputs are built outside the clock
            data = inputs(d, k % len(d['eta']), time.time_ns())
            c0 = time.process_time()
            if profiler:
                profiler.enable()
            one_tick(node_name, node, callbacks, data, state)
            if profiler:
                profiler.disable()
            return time.process_time() - c0

        profiler = None
        for k in range(50):                                        # warm up
            tick(k)
        hot = sum(tick(50 + k) for k in range(ticks)) / ticks
        paced, profiler = 0.0, cProfile.Profile() if profile else None
        next_tick = time.monotonic()
        for k in range(ticks):
            next_tick += 0.01
            time.sleep(max(0.0, next_tick - time.monotonic()))
            paced += tick(50 + ticks + k)
        out = {'hot_us_per_tick': hot * 1e6, 'paced_us_per_tick': paced / ticks * 1e6}
        if profiler:
            text = io.StringIO()
            pstats.Stats(profiler, stream=text).sort_stats('tottime').print_stats(profile)
            out['profile'] = text.getvalue()
    return out


class OpcodeCounter:
    """Bytecodes and calls per (file:line, function) while :meth:`run` runs a function."""

    def __init__(self):
        self.ops, self.calls = {}, {}

    def _trace(self, frame, event, arg):
        code = frame.f_code
        key = (f'{Path(code.co_filename).name}:{code.co_firstlineno}', code.co_name)
        if event == 'call':
            self.calls[key] = self.calls.get(key, 0) + 1
            frame.f_trace_opcodes = True
        elif event == 'opcode':
            self.ops[key] = self.ops.get(key, 0) + 1
        return self._trace

    def run(self, function, *args):
        sys.settrace(self._trace)
        try:
            function(*args)
        finally:
            sys.settrace(None)

    def summary(self, n, top=12):
        rows = sorted(self.ops.items(), key=lambda kv: -kv[1])[:top]
        return {'bytecodes': sum(self.ops.values()) / n, 'calls': sum(self.calls.values()) / n,
                'top': [{'where': f'{k[0]}:{k[1]}', 'bytecodes': v / n,
                         'calls': self.calls.get(k, 0) / n} for k, v in rows]}


def count_node(node_name, d, paths, n=200):
    """Bytecodes and calls per tick of one node (after 60 warm-up ticks)."""
    with started(node_name, paths) as (node, callbacks, state):
        counter = OpcodeCounter()
        start, next_tick = time.time_ns(), time.monotonic()
        for k in range(60 + 3 * n):  # paced, stamped on the 100 Hz grid; every 3rd counted
            next_tick += 0.01        # (a traced tick takes about a period: the others catch up)
            time.sleep(max(0.0, next_tick - time.monotonic()))
            data = inputs(d, k % len(d['eta']), start + k * 10_000_000)
            if k < 60 or k % 3:
                one_tick(node_name, node, callbacks, data, state)
            else:
                counter.run(one_tick, node_name, node, callbacks, data, state)
    return counter.summary(n)


class FakeTakes:
    """Stand-ins for the recorder's subscriptions' ``take``: each takes ten messages of
    ``data`` after every :meth:`refill`, then None (what ``PolledSubscription.take`` returns)."""

    def __init__(self, data, subscriptions):
        self.data, self.waiting = data, []
        for s in subscriptions:
            s.take = self._take()

    def _take(self):
        waiting = []
        self.waiting.append(waiting)
        return lambda: waiting.pop() if waiting else None

    def refill(self):
        now = time.time_ns()
        for waiting in self.waiting:
            waiting[:] = [(self.data, {'received_timestamp': now + k, 'source_timestamp': now + k})
                          for k in reversed(range(10))]


def count_recorder(d, n=20):
    """Bytecodes and calls per poll of the recorder: ten topics of ten messages each."""
    import os
    import tempfile
    from auv_ppsmc.nodes.recorder import Recorder
    os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    topics = [f'/auv/t{i}:geometry_msgs/msg/WrenchStamped' for i in range(10)]
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = Recorder(message_info=False, context=context, parameter_overrides=[
            Parameter('bag_path', value=os.path.join(tempfile.mkdtemp(), 'bag')),
            Parameter('topics', value=topics), Parameter('discover', value=False)])
        data = vec6_bytes(d['tau'][0], time.time_ns())
        takes = FakeTakes(data, node._subscriptions_by_topic.values())
        for _ in range(5):
            takes.refill()
            node._record_waiting()
            time.sleep(0.1)
        counter = OpcodeCounter()
        for _ in range(n):
            time.sleep(0.1)
            takes.refill()
            counter.run(node._record_waiting)
        node.close()
        node.destroy_node()
        return counter.summary(n)
    finally:
        rclpy.shutdown(context=context)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--ticks', type=int, default=1000)
    parser.add_argument('--nodes', default=','.join(NODES))
    parser.add_argument('--profile', type=int, default=0, metavar='N',
                        help='print the N functions of most own time (paced ticks, cProfile)')
    parser.add_argument('--config', action='append', metavar='YAML',
                        help='parameter file (repeatable; a bare name: the packaged one)')
    parser.add_argument('--bytecodes', action='store_true',
                        help='count bytecodes and calls per tick (per poll for the recorder)')
    parser.add_argument('--cpu-latency-us', type=int, default=-1, metavar='US',
                        help='hold this CPU wake-up latency request while measuring (what '
                             '`auv-ppsmc launch --real-time` asks: 0; default -1: none)')
    parser.add_argument('--json')
    args = parser.parse_args()
    held = CpuLatencyRequest(args.cpu_latency_us)
    if held.problem:
        parser.error(held.problem)
    paths = [config.resolve_config(c) for c in args.config or ['default']]
    d = scenario(paths)
    results = {}
    if args.bytecodes:
        for node_name in args.nodes.split(','):
            r = results[node_name] = (count_recorder(d) if node_name == 'recorder'
                                      else count_node(node_name, d, paths))
            unit = 'poll of 100 messages' if node_name == 'recorder' else 'tick'
            print(f'{node_name}: {r["bytecodes"]:.0f} bytecodes and {r["calls"]:.0f} Python '
                  f'calls per {unit}', flush=True)
            for row in r['top']:
                print(f'    {row["bytecodes"]:8.1f} {row["calls"]:6.1f}  {row["where"]}')
        if args.json:
            Path(args.json).write_text(json.dumps(results, indent=2) + '\n')
        return
    for node_name in args.nodes.split(','):
        r = measure(node_name, d, args.ticks, args.profile, paths)
        results[node_name] = r
        print(f'{node_name}: {r["hot_us_per_tick"]:.0f} us per tick hot, '
              f'{r["paced_us_per_tick"]:.0f} us paced at 100 Hz', flush=True)
        if args.profile:
            print(r['profile'])
    total = {k: sum(r[k] for r in results.values())
             for k in ('hot_us_per_tick', 'paced_us_per_tick')}
    print(f'total: {total["hot_us_per_tick"]:.0f} us hot, {total["paced_us_per_tick"]:.0f} us '
          'paced')
    if args.json:
        Path(args.json).write_text(json.dumps({'nodes': results, 'total': total}, indent=2)
                                   + '\n')


if __name__ == '__main__':
    main()
