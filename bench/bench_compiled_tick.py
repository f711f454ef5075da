"""Would compiling a node's whole tick pay? The allocator's tick, paced at 100 Hz, three ways.

In one process (no middleware delivery), CPU per tick (median of ``--ticks`` ticks, each after
a 10 ms sleep, as a node at 100 Hz):

* ``node path``: the allocator node's own per-message function on a wrench command's CDR bytes
  (decode, checks, counters, ``Allocator.allocate_one``, both outputs encoded and published);
* ``compiled lower bound``: what a tick compiled into one kernel could at best cost: the bytes
  viewed with ``np.frombuffer``, one numba kernel that decodes the wrench, checks it, applies a
  pseudo-inverse and writes both outputs into byte templates, then ``tobytes`` and the
  publisher handle's ``publish_raw`` for each (no counters, no faults, no saturation: less than
  the node does);
* its parts: the two ``publish_raw`` alone, ``frombuffer`` and the kernel alone, and an empty
  call (the harness).

Usage::

    python bench/bench_compiled_tick.py [--ticks 400] [--repeats 2] [--json FILE]
"""

import argparse
import json
from pathlib import Path
import statistics
import sys
import time

import numba
import numpy as np
import rclpy
from rclpy.parameter import Parameter

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from auv_ppsmc.nodes.allocator import AllocatorNode  # noqa: E402
from auv_ppsmc.ros.convert import array_bytes, vec6_bytes  # noqa: E402


@numba.njit(cache=False)
def tick_kernel(data, off, pinv, max_abs, out_u, off_u, out_w, off_w, stamp):
    """Decode the six numbers at ``off``, check them, u = pinv tau into ``out_u`` at ``off_u``,
    the stamp and tau into ``out_w``; False if a number is bad."""
    tau = np.empty(6)
    for i in range(6):
        tau[i] = data[off + 8 * i:off + 8 * i + 8].view(np.float64)[0]
        if not np.isfinite(tau[i]) or abs(tau[i]) > max_abs:
            return False
    for j in range(pinv.shape[0]):
        s = 0.0
        for i in range(6):
            s += pinv[j, i] * tau[i]
        out_u[off_u + 8 * j:off_u + 8 * j + 8].view(np.float64)[0] = s
    out_w[4:12].view(np.int64)[0] = stamp
    for i in range(6):
        out_w[off_w + 8 * i:off_w + 8 * i + 8].view(np.float64)[0] = tau[i]
    return True


def paced(fn, ticks):
    """Median CPU time (us) of fn(k), each call after a 10 ms sleep (the first 50 dropped)."""
    times = []
    for k in range(ticks):
        time.sleep(0.01)
        c0 = time.process_time()
        fn(k)
        times.append(time.process_time() - c0)
    return statistics.median(times[50:]) * 1e6


def cases(node, ticks):
    """name -> the function of tick k, for the node and the compiled stand-in."""
    callbacks = {s.topic_name: s.callback for s in node.subscriptions}
    callbacks.update({s.topic_name: checked for s, checked in node._polled})
    command = next(c for topic, c in callbacks.items() if topic.endswith('wrench_command'))
    pub_u, pub_w = node.pub_thrust.handle.publish_raw, node.pub_achieved.handle.publish_raw
    tau0 = np.array([10.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    datas = [vec6_bytes(tau0 + 0.01 * k, time.time_ns()) for k in range(ticks)]
    off = len(datas[0]) - 48
    out_u = np.frombuffer(bytearray(array_bytes(np.zeros(8), node.label)), np.uint8).copy()
    out_w = np.frombuffer(bytearray(vec6_bytes(np.zeros(6), 0)), np.uint8).copy()
    off_u, off_w = len(out_u) - 64, len(out_w) - 48
    pinv = np.ascontiguousarray(np.linalg.pinv(np.random.default_rng(0).normal(size=(6, 8))))

    def kernel(k):
        return tick_kernel(np.frombuffer(datas[k], np.uint8), off, pinv, 1e6, out_u, off_u,
                           out_w, off_w, k)

    def compiled(k):
        if kernel(k):
            pub_u(out_u.tobytes())
            pub_w(out_w.tobytes())

    kernel(0)                                              # compile outside the clock
    bytes_u, bytes_w = out_u.tobytes(), out_w.tobytes()
    return {'node path': lambda k: command(datas[k]),
            'compiled lower bound': compiled,
            'two publish_raw': lambda k: (pub_u(bytes_u), pub_w(bytes_w)),
            'frombuffer + kernel': kernel,
            'empty call': lambda k: None}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--ticks', type=int, default=400)
    parser.add_argument('--repeats', type=int, default=2)
    parser.add_argument('--json')
    args = parser.parse_args(argv)
    context = rclpy.Context()
    rclpy.init(context=context)
    results = {}
    try:
        node = AllocatorNode(context=context,
                             parameter_overrides=[Parameter('use_sim_time', value=False)])
        for _ in range(args.repeats):
            for name, fn in cases(node, args.ticks).items():
                results.setdefault(name, []).append(round(paced(fn, args.ticks), 1))
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    for name, values in results.items():
        print(f'{name}: ' + ', '.join(f'{v:.0f}' for v in values) + ' us per tick (paced, CPU)')
    if args.json:
        Path(args.json).write_text(json.dumps({'us_per_tick_paced': results}, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
