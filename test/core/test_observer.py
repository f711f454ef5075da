"""AFTSMDO: converges to a known synthetic disturbance; stays finite for stiff gains."""

import numpy as np

from auv_ppsmc import config
from auv_ppsmc.core.observer import Aftsmdo, ObserverGains


AMPLITUDE = np.array([0.3, -0.2, 0.1, 1.5, -1.0, 0.8])
BOUND = 0.03 * np.abs(AMPLITUDE) + 1e-3       # 3 % of each axis' amplitude


def synthetic(t):
    """A known lumped disturbance Theta(t) (earth-frame acceleration) per axis."""
    w = np.array([0.5, 0.3, 0.2, 1.0, 0.7, 0.4])
    return AMPLITUDE * np.sin(w * t + 1.0) + 0.05


def run_observer(settings, duration=10.0, dt=0.01):
    """eta_ddot = f0 + Theta with f0 = -eta_dot (a damped plant), integrated finely."""
    obs = Aftsmdo(ObserverGains.from_settings(settings))
    v = np.zeros(6)
    obs.reset(v)
    fine = 20
    errs, t = [], 0.0
    for _ in range(int(duration / dt)):
        f0_start = -v
        for i in range(fine):
            tt = t + i * dt / fine
            v = v + dt / fine * (-v + synthetic(tt))
        t += dt
        est = obs.step(dt, v, f0_start, -v)
        errs.append(np.abs(est - synthetic(t)))
    return np.array(errs)


def test_observer_converges_to_known_disturbance_at_100_hz():
    errs = run_observer(config.load_settings())
    assert np.all(np.isfinite(errs))
    assert np.all(np.max(errs[-300:], axis=0) < BOUND)     # the last 3 s
    assert np.max(errs[:5]) > 0.1                # it did have to converge


def test_observer_converges_at_paper_rate():
    s = config.load_settings(overrides=['rate_hz=1000', 'observer.substeps=1'])
    errs = run_observer(s, duration=6.0, dt=0.001)
    assert np.all(np.max(errs[-2000:], axis=0) < BOUND)


def test_adaptive_gain_bounded_with_paper_l0_at_10ms():
    """The exact Filippov step keeps f finite even with a single 10 ms sub-step."""
    s = config.load_settings(overrides=['observer.substeps=1'])
    errs = run_observer(s, duration=5.0)
    assert np.all(np.isfinite(errs))
    assert np.all(np.max(errs[-100:], axis=0) < BOUND)


def one_call_and_general(eta_dot, seed):
    """The nominal vehicle of the default settings, a random generator, and two observers with
    its gains reset at ``eta_dot``: one for the one-call path, one for ``step``."""
    from auv_ppsmc.core.vehicle import Vehicle
    settings = config.load_settings()
    gains = ObserverGains.from_settings(settings)
    one_call, general = Aftsmdo(gains), Aftsmdo(gains)
    one_call.reset(eta_dot)
    general.reset(eta_dot)
    return Vehicle.nominal(settings), np.random.default_rng(seed), one_call, general


def test_step_measured_is_step_with_the_nodes_conversions():
    """The observer node's real-time one-call path (eta_dot = J nu and f0 in the kernel, the
    estimate as a body force) follows step fed by the Python conversions over 300 ticks of
    varying length, to rounding (J nu is summed in another order than J's product)."""
    from auv_ppsmc.core import frames
    eta, nu = np.array([0.0, 0, 0, 0.1, 0.05, 0.3]), np.array([0.5, 0.1, 0, 0, 0, 0.05])
    eta_dot = np.einsum('ij,j->i', frames.jacobian(eta), nu)
    vehicle, rng, one_call, general = one_call_and_general(eta_dot, seed=7)
    worst = 0.0
    for k in range(300):
        dt = 0.01 + rng.uniform(-5e-4, 5e-4)
        tau = 20 * np.sin(0.1 * k + np.arange(6))
        eta1, nu1 = eta + dt * eta_dot, nu + rng.normal(0, 0.01, 6)
        x = np.array([eta, nu, eta1, nu1, tau])
        theta, force, eta_dot1, finite = one_call.step_measured(dt, x, vehicle.model)
        eta_dot_ref = np.einsum('ij,j->i', frames.jacobian(eta1), nu1)
        theta_ref = general.step(dt, eta_dot_ref,
                                 vehicle.nominal_earth_acceleration(eta, nu, tau),
                                 vehicle.nominal_earth_acceleration(eta1, nu1, tau))
        assert finite
        np.testing.assert_allclose(eta_dot1, eta_dot_ref, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(force, vehicle.body_force_from_earth_acceleration(
            eta1, theta_ref), rtol=1e-9, atol=1e-9)
        worst = max(worst, float(np.max(np.abs(theta - theta_ref))))
        eta, nu, eta_dot = eta1, nu1, eta_dot1
    assert worst < 1e-9
    np.testing.assert_allclose(one_call.state.as_vector(), general.state.as_vector(),
                               rtol=1e-9, atol=1e-9)


def test_step_measured_with_a_given_eta_dot_is_step_bit_for_bit():
    """Rows ESTIMATED (the observer node with the state estimator, real time): the kernel
    takes the sixth row as eta_dot; the estimate, its body force and the whole state equal
    step fed the same eta_dot and the Python f0 and force, bit for bit, over 300 ticks."""
    eta, nu = np.array([0.0, 0, 0, 0.1, 0.05, 0.3]), np.array([0.5, 0.1, 0, 0, 0, 0.05])
    eta_dot = np.random.default_rng(12).normal(0, 0.3, 6)
    vehicle, rng, one_call, general = one_call_and_general(eta_dot, seed=11)
    for k in range(300):
        dt = 0.01 + rng.uniform(-5e-4, 5e-4)
        tau = 20 * np.sin(0.1 * k + np.arange(6))
        eta1, nu1, eta_dot1 = eta + dt * eta_dot, nu + rng.normal(0, 0.01, 6), \
            eta_dot + rng.normal(0, 0.05, 6)
        x = np.array([eta, nu, eta1, nu1, tau, eta_dot1])
        theta, force, eta_dot_out, finite = one_call.step_measured(dt, x, vehicle.model)
        theta_ref = general.step(dt, eta_dot1,
                                 vehicle.nominal_earth_acceleration(eta, nu, tau),
                                 vehicle.nominal_earth_acceleration(eta1, nu1, tau))
        assert finite
        assert np.array_equal(eta_dot_out, eta_dot1)
        assert np.array_equal(theta, theta_ref)
        assert np.array_equal(force, vehicle.body_force_from_earth_acceleration(eta1, theta_ref))
        eta, nu, eta_dot = eta1, nu1, eta_dot1
    assert np.array_equal(one_call.state.as_vector(), general.state.as_vector())
