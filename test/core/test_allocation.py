"""Thrust allocation: B from geometry, B pinv(B) = I, limits, failures, finiteness."""

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from auv_ppsmc import config
from auv_ppsmc.core.allocation import Allocator, allocation_matrix

SETTINGS = config.load_settings()
S = np.sin(np.pi / 4)
R, RH = 0.381, 0.508
NOTE_B = np.array([
    [S, -S, -S, S, 0, 0, 0, 0],
    [S, S, -S, -S, 0, 0, 0, 0],
    [0, 0, 0, 0, -1, -1, -1, -1],
    [0, 0, 0, 0, S * R, S * R, -S * R, -S * R],
    [0, 0, 0, 0, S * R, -S * R, -S * R, S * R],
    [RH, -RH, RH, -RH, 0, 0, 0, 0]])


def make(**changes):
    return Allocator.from_settings(SETTINGS.replace(**changes))


def test_matrix_from_geometry_is_the_papers_layout_with_full_rank():
    b = allocation_matrix(SETTINGS['thrusters.positions'], SETTINGS['thrusters.directions'])
    assert np.allclose(b, NOTE_B, atol=1e-12)
    assert np.linalg.matrix_rank(b) == 6


def test_pseudo_inverse_is_a_right_inverse_and_minimum_norm():
    a = make()
    assert np.allclose(a.b @ a.pinv, np.eye(6), atol=1e-12)
    explicit = a.b.T @ np.linalg.inv(a.b @ a.b.T)          # eq. (67)
    assert np.allclose(a.pinv, explicit)


def test_small_wrench_is_reproduced_exactly():
    a = make()
    tau = np.array([10.0, -5.0, 3.0, 1.0, -2.0, 0.5])
    u, achieved, ratio = a.allocate(tau)
    assert np.allclose(achieved, tau) and ratio == 1.0


@pytest.mark.parametrize('mode', ['scale', 'clip'])
def test_limits_hold_for_huge_wrenches(mode):
    a = make(**{'thrusters.saturation': mode, 'thrusters.max_thrust': 100.0})
    tau = np.random.default_rng(0).normal(size=(200, 6)) * 1e4
    u, achieved, ratio = a.allocate(tau)
    assert np.all(np.abs(u) <= 100.0 + 1e-9)
    assert np.all(ratio > 1.0)


def test_scaling_keeps_the_wrench_direction():
    a = make(**{'thrusters.max_thrust': 50.0})
    tau = np.array([1e3, 2e2, -3e2, 10.0, 0.0, 40.0])
    _, achieved, ratio = a.allocate(tau)
    cos = achieved @ tau / np.linalg.norm(achieved) / np.linalg.norm(tau)
    assert np.isclose(cos, 1.0) and ratio > 1


def test_failed_thrusters_produce_nothing_and_rest_still_full_rank():
    failed = [True, False, False, False, False, False, True, False]   # one h and one v
    a = make(**{'thrusters.failed': failed})
    assert a.rank == 6
    tau = np.array([5.0, 5.0, 5.0, 0.5, 0.5, 0.5])
    u, achieved, _ = a.allocate(tau)
    assert u[0] == 0.0 and u[6] == 0.0
    assert np.allclose(achieved, tau)


def test_non_finite_wrench_gives_zero_thrust():
    u, achieved, _ = make().allocate(np.array([np.nan, 0, 0, 0, np.inf, 0]))
    assert np.all(u == 0.0) and np.all(np.isfinite(achieved))


@settings(max_examples=200, deadline=None)
@given(tau=st.lists(st.floats(-2e3, 2e3), min_size=6, max_size=6),
       mode=st.sampled_from(['scale', 'clip']), failed=st.sampled_from([(), (2,), (1, 6)]))
def test_allocate_one_gives_the_floats_of_allocate(tau, mode, failed):
    """The nodes' per-tick path (struct in, floats out) equals the array path, bit for bit."""
    a = make(**{'thrusters.saturation': mode})
    if failed:
        a.set_failed([i in failed for i in range(8)])
    u, achieved, ratio = a.allocate(np.array(tau))
    u1, achieved1, ratio1 = a.allocate_one(tuple(tau))
    assert all(type(v) is float for v in u1 + achieved1) and type(ratio1) is float
    assert u1 == np.asarray(u).tolist() and achieved1 == np.asarray(achieved).tolist()
    assert ratio1 == float(ratio)


@given(st.lists(st.one_of(st.floats(-700, 700), st.just(float('nan')), st.just(float('inf'))),
                min_size=8, max_size=8))
def test_within_limits_of_floats_is_that_of_the_array(u):
    """within_limits of a list (plant_sim's path, no numpy) answers as for the array, and as
    the elementwise bounds: lower (1 + tol) <= u <= upper (1 + tol)."""
    alloc = Allocator.from_settings(config.load_settings())
    want = bool(np.all(np.asarray(u) <= alloc.upper * (1 + 1e-9))
                and np.all(np.asarray(u) >= alloc.lower * (1 + 1e-9)))
    assert alloc.within_limits(u) is want
    assert alloc.within_limits(tuple(u)) is want
    assert alloc.within_limits(np.asarray(u)) is want
