"""DurationHistogram: percentiles within half a bin of the exact order statistic."""

from hypothesis import given, strategies as st
import numpy as np
import pytest

from auv_ppsmc.ros.durations import BIN_NS, BINS, DurationHistogram

DURATIONS = st.lists(st.one_of(st.integers(0, 3 * BIN_NS * 100),          # typical latencies
                               st.integers(BINS * BIN_NS - 50, BINS * BIN_NS + 10 ** 9)),
                     min_size=1, max_size=300)


@given(samples=DURATIONS, q=st.sampled_from([0.0, 1.0, 50.0, 99.0, 100.0]))
def test_percentile_is_the_order_statistic_to_half_a_bin(samples, q):
    """Against numpy's inverted_cdf percentile of the same samples: within BIN_NS / 2 for a
    binned one, exact for one beyond the last bin; the max exact."""
    h = DurationHistogram()
    for s in samples:
        h.add(s)
    exact = float(np.percentile(np.array(samples, float), q, method='inverted_cdf'))
    got = h.percentile_ms(q) * 1e6
    if exact < BINS * BIN_NS:
        assert abs(got - exact) <= BIN_NS / 2 + 1e-6
    else:
        assert got == pytest.approx(exact, rel=1e-12)
    assert len(h) == len(samples)
    assert h.max_ms == pytest.approx(max(samples) * 1e-6, rel=1e-12)


def test_empty_and_negative():
    """No samples: NaN; a negative duration (clocks apart) counts as zero."""
    h = DurationHistogram()
    assert np.isnan(h.percentile_ms(50)) and np.isnan(h.max_ms)
    h.add(-5)
    assert h.percentile_ms(50) == BIN_NS / 2 * 1e-6 and h.max_ms == 0.0
