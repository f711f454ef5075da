"""Percentiles of a stream of durations in constant time and memory (a node's latencies and
timer periods, reported in its ``/diagnostics`` once a second for as long as it runs).

In: durations in ns, one :meth:`DurationHistogram.add` each (a few hundred ns). Out:
``percentile_ms(q)`` and ``max_ms`` over every duration added so far, ``len()``. Durations
up to ``BINS * BIN_NS`` (100 ms) are counted in 10 µs bins and a percentile is the middle of
its bin (within 5 µs of the exact order statistic); longer ones are kept exactly (rare: each
is a stall). A percentile is the order statistic at rank ceil(q n / 100) (numpy's
``inverted_cdf``).

Why: the percentiles of a list of every sample cost ~1 ms a second after 45 s and ~10 ms a
second after 17 minutes, inside the control chain's SCHED_FIFO processes; this costs a
cumulative sum over the bins (tens of µs) whatever the run's length (docs/realtime.md).
"""

from array import array
import math

import numpy as np

#: Width of a bin (ns) and number of bins: 10 µs to 100 ms.
BIN_NS = 10_000
BINS = 10_000


class DurationHistogram:
    """Counts of durations (ns) in BIN_NS bins up to BINS * BIN_NS, the longer ones exact."""

    def __init__(self):
        self.counts = array('q', bytes(8 * BINS))    # an add is a list-like increment
        self.long = []
        self.n = 0
        self.peak = None

    def add(self, ns):
        """Count one duration (ns; a negative one, from clocks apart, counts as 0)."""
        ns = max(int(ns), 0)
        i = ns // BIN_NS
        if i < BINS:
            self.counts[i] += 1
        else:
            self.long.append(ns)
        self.n += 1
        if self.peak is None or ns > self.peak:
            self.peak = ns

    def __len__(self):
        return self.n

    def percentile_ms(self, q):
        """The q-th percentile (ms) of the durations added (NaN when none)."""
        if not self.n:
            return math.nan
        rank = max(1, math.ceil(q / 100.0 * self.n))        # 1-based order statistic
        cumulative = np.cumsum(np.frombuffer(self.counts, np.int64))
        if rank <= cumulative[-1]:
            i = int(np.searchsorted(cumulative, rank))
            return (i + 0.5) * BIN_NS * 1e-6
        return sorted(self.long)[rank - int(cumulative[-1]) - 1] * 1e-6

    @property
    def max_ms(self):
        return math.nan if self.peak is None else self.peak * 1e-6
