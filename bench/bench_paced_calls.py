"""What one call costs after the machine idled, as a node's does every 10 ms (the paced cost).

For a few calls of the kind a node's tick is made of (a Python function, a numba kernel with
one and with eight array arguments, ``np.frombuffer`` and a kernel, a small numpy ufunc), the
median wall time of the call right after each of: a 0.1 ms ``time.sleep`` (about back to
back), a 1 ms and a 10 ms sleep (the CPU idles: on a VM the vCPU halts), and a 10 ms busy spin
(10 ms of other work). The 10 ms sleep is a node's life at 100 Hz: its ratio to the 0.1 ms
sleep is what going cold costs a call, and a tick pays it for every distinct function, object
and library it touches, whatever its arithmetic (docs/realtime.md "One call per node tick").

Usage::

    python bench/bench_paced_calls.py [--calls 300] [--cpu-latency-us 0]
        [--json bench/results/paced_calls.json]

``--cpu-latency-us US``: hold that CPU wake-up latency request while measuring (what
``auv-ppsmc launch --real-time`` asks; default -1: none, the machine as it idles).
"""

import argparse
import json
import os
from pathlib import Path
import statistics
import sys
import time

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from auv_ppsmc.ros.node_util import CpuLatencyRequest  # noqa: E402


@numba.njit(cache=True)
def _one(a):
    return a[0]


@numba.njit(cache=True)
def _eight(a, b, c, d, e, f, g, h):
    return a[0] + h[0]


ARRAY = np.zeros(8)
BYTES = bytes(100)
CALLS = {
    'python function': lambda: len(BYTES),
    'numba, 1 array': lambda: _one(ARRAY),
    'numba, 8 arrays': lambda: _eight(ARRAY, ARRAY, ARRAY, ARRAY, ARRAY, ARRAY, ARRAY, ARRAY),
    'np.frombuffer + numba': lambda: _one(np.frombuffer(BYTES, np.uint8)),
    'numpy ufunc on (6,)': lambda: np.isfinite(ARRAY[:6]).all(),
}


def _spin(seconds):
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


WAITS = {
    'sleep 0.1 ms': lambda: time.sleep(0.0001),
    'sleep 1 ms': lambda: time.sleep(0.001),
    'sleep 10 ms': lambda: time.sleep(0.01),
    'spin 10 ms': lambda: _spin(0.01),
}


def measure(call, wait, n):
    """Median wall time (us) of ``call`` right after ``wait``, over ``n`` calls."""
    times = []
    for _ in range(n):
        wait()
        t0 = time.perf_counter_ns()
        call()
        times.append(time.perf_counter_ns() - t0)
    return statistics.median(times) / 1000


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--calls', type=int, default=300)
    parser.add_argument('--cpu-latency-us', type=int, default=-1, metavar='US')
    parser.add_argument('--json')
    args = parser.parse_args()
    held = CpuLatencyRequest(args.cpu_latency_us)
    if held.problem:
        parser.error(held.problem)
    for call in CALLS.values():
        call()                                   # compile / load the kernels first
    results = {name: {w: measure(call, wait, args.calls) for w, wait in WAITS.items()}
               for name, call in CALLS.items()}
    print('| call | ' + ' | '.join(WAITS) + ' | sleep 10 ms / sleep 0.1 ms |')
    print('|---|' + '---:|' * (len(WAITS) + 1))
    for name, row in results.items():
        ratio = row['sleep 10 ms'] / row['sleep 0.1 ms']
        print(f'| {name} | ' + ' | '.join(f'{v:.1f}' for v in row.values())
              + f' | {ratio:.0f} |')
    print(f'(median wall us per call; load average {os.getloadavg()[0]:.2f})')
    if args.json:
        Path(args.json).write_text(json.dumps({
            'date': time.strftime('%Y-%m-%d %H:%M'), 'calls': args.calls,
            'cpu_latency_us': args.cpu_latency_us,
            'load_avg': os.getloadavg()[0], 'us': results}, indent=2) + '\n')


if __name__ == '__main__':
    main()
