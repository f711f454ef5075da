"""The sampled-data check flags Table 2 at 100 Hz and accepts the shipped configurations."""

import numpy as np
import pytest

from auv_ppsmc import config
from auv_ppsmc.core import stability


def load(name, *overrides):
    return config.load_settings([config.resolve_config(name)], overrides)


def test_table2_at_100hz_is_flagged_unstable():
    s = load('paper', 'rate_hz=100.0')
    report = stability.check(s)
    assert not report.ok
    assert any(lp.name == 'ppsmc' and not lp.ok for lp in report.loops)
    assert 'UNSTABLE' in report.summary()


@pytest.mark.parametrize('name', ['default', 'paper'])
def test_shipped_configurations_pass(name):
    report = stability.check(load(name))
    assert report.ok, report.summary()
    assert report.margin > 0


def test_observer_needs_substeps_at_100hz_with_table2_boundary_layer():
    assert not stability.observer_loop(load('default', 'observer.substeps=1'), 0.01).ok
    assert stability.observer_loop(load('default'), 0.01).ok


def test_closed_form_zoh_matches_matrix_exponential():
    for dt, kp, kd in [(0.01, 2000.0, 450.0), (0.001, 2e4, 450.0), (0.01, 10.0, 7.0)]:
        assert np.isclose(stability.pd_loop_radius(dt, kp, kd),
                          stability.continuous_check(dt, kp, kd))


def test_delay_makes_a_marginal_loop_unstable():
    s = load('default')
    assert stability.check(s).ok
    assert not stability.check(s, delay_ticks=3).ok


def test_refuse_policy_raises_in_the_simulator():
    from auv_ppsmc.core.simulate import simulate
    s = load('paper', 'rate_hz=100.0', 'stability.policy=refuse', 'duration_s=0.1')
    with pytest.raises(stability.UnstableConfiguration):
        simulate(s)


@pytest.mark.parametrize('delay', [0, 1, 4, 17])
@pytest.mark.parametrize('gain', [0.5, 1.0, 1.7])
def test_measured_loop_without_estimator_matches_the_delayed_pd_loop(delay, gain):
    """The loop matrix built in one pass (all unit columns at once) has the spectral radius of
    the independent closed form with the delay on the actuation (the same characteristic
    polynomial but for zeros)."""
    dt, k_p, k_d = 0.01, 4.0, 4.5
    m = stability.estimated_pd_loop(dt, k_p, k_d, gain, delay, 0)[0]
    expected = stability.pd_loop_radius(dt, k_p, k_d, gain, delay_ticks=delay)
    assert stability._spectral_radius(m) == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_cached_radius_of_the_estimated_loop_is_the_computed_one():
    """The cache of the estimator loop's radius (a live parameter change checks mostly the
    same loops again) returns what the loop's own matrix gives, for each delay and gain."""
    s = load('vehicle', 'estimator.enabled=true', 'estimator.pose_latency_s=0.03')
    kg = stability._kalman_gains(s, 0.01)[0]
    key = tuple(map(tuple, kg.tolist()))
    for delay, gain in ((2, 0.5), (3, 1.0), (4, 1.7)):
        m = stability.estimated_pd_loop(0.01, 4.0, 4.5, gain, delay, 3, kg)[0]
        for _ in range(2):                                   # computed, then from the cache
            assert stability._estimated_radius(0.01, 4.0, 4.5, gain, delay, 3, key) == (
                stability._spectral_radius(m))
