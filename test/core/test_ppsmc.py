"""PP-SMC: Definitions 1-2, S1' = Lambda e_ddot + P1 by finite differences, the law (61)."""

import dataclasses

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from auv_ppsmc import config
from auv_ppsmc.core.controllers.ppsmc import (NONFINITE, Ppsmc, PpsmcGains, error_transformation,
                                              performance_function, sliding_terms, VIOLATED)
from auv_ppsmc.core.vehicle import Vehicle

SETTINGS = config.load_settings()
GAINS = PpsmcGains.from_settings(SETTINGS)


def test_error_transformation_definition_1():
    t_c = 5.5
    t = np.linspace(0, 8, 801)
    phi, phi_dot, phi_ddot = error_transformation(t, t_c)
    assert phi[0] == 0 and phi_dot[0] == 0                       # property 2
    assert np.all(np.diff(phi[t < t_c]) > 0)                     # property 3: increasing
    assert np.all(phi[t >= t_c] == 1.0)
    assert abs(error_transformation(t_c - 1e-9, t_c)[1]) < 1e-6  # phi'(T_c) = 0
    # derivatives are the derivatives (central differences)
    h = 1e-5
    tt = np.linspace(0.1, 5.4, 50)
    fd1 = (error_transformation(tt + h, t_c)[0] - error_transformation(tt - h, t_c)[0]) / 2 / h
    fd2 = (error_transformation(tt + h, t_c)[1] - error_transformation(tt - h, t_c)[1]) / 2 / h
    assert np.allclose(error_transformation(tt, t_c)[1], fd1, atol=1e-6)
    assert np.allclose(error_transformation(tt, t_c)[2], fd2, atol=1e-5)


def test_performance_function_definition_2():
    t = np.linspace(0, 8, 801)
    l_val, l_dot = performance_function(t, 5.5, 0.8, 0.01)
    assert np.isclose(l_val[0], 0.8)                             # l(0) = vartheta
    assert np.all(np.diff(l_val[t < 5.5]) <= 0)                  # non-increasing ...
    assert np.all(np.diff(l_val[t < 4.5]) < 0)                   # ... strictly (float64)
    assert np.all(l_val[t >= 5.5] == 0.01)                       # sigma after T
    assert np.all(np.isfinite(l_dot)) and np.all(l_dot <= 0)
    h = 1e-6
    tt = np.linspace(0.1, 5.3, 40)
    fd = (performance_function(tt + h, 5.5, 0.8, 0.01)[0]
          - performance_function(tt - h, 5.5, 0.8, 0.01)[0]) / 2 / h
    assert np.allclose(performance_function(tt, 5.5, 0.8, 0.01)[1], fd, rtol=1e-5,
                       atol=1e-8)


def _error(t):
    """A smooth error inside the funnels, with analytic derivatives."""
    amp = np.array([0.004, -0.003, 0.002, 0.003, -0.002, 0.001])
    w = np.array([1.0, 1.3, 0.7, 2.0, 1.7, 0.9])
    p = np.arange(6) * 0.4
    return (amp * np.sin(w * t + p), amp * w * np.cos(w * t + p),
            -amp * w * w * np.sin(w * t + p))


@pytest.mark.parametrize('t', [0.7, 2.0, 3.5, 4.9, 5.3, 6.0, 20.0])
def test_s1_dot_equals_lambda_e_ddot_plus_p1(t):
    h = 1e-6
    e, e_dot, e_ddot = _error(t)
    st = sliding_terms(t, e, e_dot, GAINS)
    assert np.all(st['inside_a']) and np.all(st['inside_b'])
    s_plus = sliding_terms(t + h, *_error(t + h)[:2], GAINS)['s1']
    s_minus = sliding_terms(t - h, *_error(t - h)[:2], GAINS)['s1']
    fd = (s_plus - s_minus) / (2 * h)
    predicted = st['lam'] * e_ddot + st['p1']
    assert np.allclose(predicted, fd, rtol=1e-5, atol=1e-4 * np.max(np.abs(fd)))


ERRORS = st.lists(st.floats(-30.0, 30.0), min_size=6, max_size=6).map(np.array)


@settings(max_examples=200)
@given(t=st.floats(0.0, 20.0), e=ERRORS, e_dot=ERRORS)
def test_barrier_guard_keeps_gains_finite_outside_the_funnel(t, e, e_dot):
    """Any error, inside or far outside the funnels, at any time (200 generated cases)."""
    terms = sliding_terms(t, e, e_dot, GAINS)
    for key in ('h_a', 'h_b', 's1', 'lam', 'p1'):
        assert np.all(np.isfinite(terms[key])), key
    assert np.all(terms['h_a'] > 0) and np.all(terms['h_b'] > 0)


SAMPLES = st.lists(st.floats(-3.0, 3.0), min_size=36, max_size=36).map(
    lambda v: np.array(v).reshape(6, 6))


@settings(max_examples=60, deadline=None)
@given(steps=st.lists(st.tuples(SAMPLES, st.sampled_from([0.0, 0.01, 0.013]), st.booleans()),
                      min_size=1, max_size=6),
       restart=st.booleans())
def test_step_packed_is_step_with_the_nodes_conversions(steps, restart):
    """The controller node's one-call path (reference carried h s ahead, theta_hat from a body
    force, origins kept) gives step's wrench bit for bit and the same info, over a sequence
    with funnel violations and restarts (errors of up to 6 m / rad leave the funnels)."""
    gains = dataclasses.replace(GAINS, restart_on_violation=restart)
    vehicle = Vehicle.nominal(SETTINGS)
    packed, general = Ppsmc(gains, vehicle), Ppsmc(gains, vehicle)
    packed.reset(0.5)
    general.reset(0.5)
    for k, (x, h, use_force) in enumerate(steps):
        t = 0.6 + 0.37 * k
        eta, nu, eta_d, eta_d_dot, eta_d_ddot, force = (r.copy() for r in x)
        tau, code = packed.step_packed(t, h, x, use_force)
        theta_hat = (vehicle.earth_acceleration_from_body_force(eta, force) if use_force
                     else np.zeros(6))
        if h:
            eta_d, eta_d_dot = (eta_d + h * eta_d_dot + 0.5 * h * h * eta_d_ddot,
                                eta_d_dot + h * eta_d_ddot)
        tau_ref, info_ref = general.step(t, eta, nu, (eta_d, eta_d_dot, eta_d_ddot), theta_hat)
        assert tau.tobytes() == tau_ref.tobytes()
        assert bool(code & VIOLATED) == bool(info_ref['violation'].any())
        assert not code & NONFINITE
        info = packed.packed_info()
        assert info.keys() == info_ref.keys()
        for key, value in info_ref.items():
            np.testing.assert_array_equal(info[key], value, err_msg=key)
        np.testing.assert_array_equal(packed.restarts, general.restarts)
        np.testing.assert_array_equal(np.broadcast_to(packed.t0, (1, 6)),
                                      np.broadcast_to(general.t0, (1, 6)))
