"""The state estimator on known signals: the Kalman recursion, the stationary gain, the filter on
the nominal vehicle's own motion, latency compensation and stale (held) values."""

from hypothesis import given, strategies as st
import numpy as np
import pytest

from auv_ppsmc import config
from auv_ppsmc.core.estimator import (EstimatorGains, predict_axis, StateEstimator,
                                      steady_state_gain, update_axis)
from auv_ppsmc.core.navigation import NavigationSensor
from auv_ppsmc.core.plant import Plant
from auv_ppsmc.core.vehicle import Vehicle

DT = 0.01
EXACT_PLANT = ['uncertainty.rigid_body=0.0', 'uncertainty.added_mass=0.0',
               'uncertainty.damping=0.0', 'uncertainty.restoring=0.0', 'uncertainty.r_g=0.0',
               'disturbance.paper_scale=0.0']


def _list(v):
    return '[' + ', '.join(repr(float(x)) for x in v) + ']'


UNIT = st.floats(-3.0, 3.0)


@given(s=st.lists(UNIT, min_size=3, max_size=3).map(np.array),
       m=st.lists(UNIT, min_size=9, max_size=9).map(lambda v: np.reshape(v, (3, 3))),
       a=UNIT, z=UNIT, q_acc=st.floats(0.0, 1.0), q_walk=st.floats(0.0, 0.1),
       r=st.floats(1e-3, 10.0), row=st.sampled_from([0, 1]))
def test_predict_and_update_are_the_kalman_equations(s, m, a, z, q_acc, q_walk, r, row):
    f = np.array([[1, DT, DT * DT / 2], [0, 1, DT], [0, 0, 1]])
    g = np.array([DT * DT / 2, DT, 0.0])
    p = m @ m.T + np.eye(3)                              # a covariance
    s_ref = f @ s + g * a
    p_ref = f @ p @ f.T + q_acc * np.outer(g, g) + np.diag([0, 0, q_walk])
    s1, p1 = s.copy(), p.copy()
    predict_axis(s1, p1, a, DT, q_acc, q_walk)
    assert np.allclose(s1, s_ref) and np.allclose(p1, p_ref)
    h = np.eye(3)[row]
    k = p_ref @ h / (h @ p_ref @ h + r)
    s_upd = s_ref + k * (z - s_ref[row])
    p_upd = (np.eye(3) - np.outer(k, h)) @ p_ref
    s2, p2 = s_ref.copy(), p_ref.copy()
    update_axis(s2, p2, z, r, row)
    assert np.allclose(s2, s_upd) and np.allclose(p2, p_upd)


def test_stationary_gain_is_the_limit_of_the_recursion():
    eta_var, rate_var, acc, walk = 0.002 ** 2, 0.003 ** 2, 0.01, 0.005
    k_ss, p_ss = steady_state_gain(DT, eta_var, rate_var, acc, walk)
    s, p = np.zeros(3), np.diag([eta_var, rate_var, 1.0])
    for _ in range(20000):
        predict_axis(s, p, 0.0, DT, acc ** 2, walk ** 2 * DT)
        p_pred = p.copy()
        update_axis(s, p, 0.0, eta_var, 0)
        update_axis(s, p, 0.0, rate_var, 1)
    h = np.eye(3)[:2]
    k = p_pred @ h.T @ np.linalg.inv(h @ p_pred @ h.T + np.diag([eta_var, rate_var]))
    assert np.allclose(k, k_ss, rtol=1e-6, atol=1e-10)
    assert np.allclose(p, p_ss, rtol=1e-6, atol=1e-14)


def _filtered_run(overrides, n=1500, tau_of=None):
    """The nominal vehicle itself as the plant (the filter's model is exact), driven by a known
    thrust signal; returns (true states, delivered, estimates) as (n, 12) arrays."""
    s = config.load_settings(overrides=EXACT_PLANT + list(overrides))
    plant, nominal = Plant.from_settings(s), Vehicle.nominal(s)
    sensor = NavigationSensor.from_settings(s)
    est = StateEstimator.from_settings(s, nominal)
    x = np.concatenate([s['initial.eta'], s['initial.nu']])
    tau = np.zeros(6)
    true, got, hat = [], [], []
    for k in range(n):
        t = k * DT
        eta_m, nu_m = sensor.measure(t, x)
        eta_h, nu_h, _ = est.step(k, eta_m, nu_m, tau)
        true.append(x.copy())
        got.append(np.concatenate([eta_m, nu_m]))
        hat.append(np.concatenate([eta_h[0], nu_h[0]]))
        tau = (tau_of or _known_thrust)(t)
        x = plant.step(t, x, tau, DT, 1)
    return np.array(true), np.array(got), np.array(hat)


def _known_thrust(t):
    return np.array([30 * np.sin(0.5 * t), 20 * np.cos(0.3 * t), 10 * np.sin(t),
                     np.sin(0.7 * t), 0.5, -0.5 * np.cos(t)])


NOISE = [0.01, 0.01, 0.01, 0.001, 0.001, 0.001, 0.005, 0.005, 0.005, 5e-4, 5e-4, 5e-4]
ASSUMED = [f'estimator.eta_std={_list(NOISE[:6])}', f'estimator.nu_std={_list(NOISE[6:])}',
           'estimator.enabled=true']


def test_filter_on_known_motion_is_unbiased_and_quieter_than_the_sensor():
    true, got, hat = _filtered_run([f'sensors.noise_std={_list(NOISE)}'] + ASSUMED)
    err, raw = (hat - true)[200:], (got - true)[200:]
    # the filter's error is slow (its bandwidth is ~1 rad/s), so judge its mean against the
    # sensor noise it removes: no systematic offset beyond a tenth of it
    assert np.all(np.abs(err.mean(axis=0)) < 0.1 * raw.std(axis=0))
    ratio = err.std(axis=0) / raw.std(axis=0)
    assert np.all(ratio[:6] < 0.2), ratio                   # pose: 5x quieter at least
    assert np.all(ratio[6:] < 0.7), ratio                   # velocity


def test_latency_is_compensated_by_prediction():
    late = [f'sensors.latency_s={_list([0.05] * 12)}', 'estimator.enabled=true',
            f'estimator.eta_std={_list([1e-4] * 6)}', f'estimator.nu_std={_list([1e-4] * 6)}']
    true, got, naive = _filtered_run(late + ['estimator.pose_latency_s=0.0',
                                             'estimator.twist_latency_s=0.0'])
    _, _, comp = _filtered_run(late + ['estimator.pose_latency_s=0.05',
                                       'estimator.twist_latency_s=0.05'])
    delay_err = np.abs(got - true)[200:].max(axis=0)
    naive_err = np.abs(naive - true)[200:].max(axis=0)
    comp_err = np.abs(comp - true)[200:].max(axis=0)
    moving = delay_err > 1e-4                                  # channels that move in 50 ms
    assert np.all(comp_err[moving] < 0.1 * delay_err[moving])
    assert np.all(naive_err[moving] > 0.5 * delay_err[moving])


def test_stale_values_are_not_taken_as_new():
    held = [f'sensors.update_period_s={_list([0.2] * 12)}', 'estimator.enabled=true',
            f'estimator.eta_std={_list([1e-3] * 6)}', f'estimator.nu_std={_list([1e-3] * 6)}']
    true, got, aware = _filtered_run(held)
    _, _, naive = _filtered_run(held + ['estimator.stale_ticks=0'])
    hold_err = np.abs(got - true)[200:, :6].max()
    aware_err = np.abs(aware - true)[200:, :6].max()
    naive_err = np.abs(naive - true)[200:, :6].max()
    assert aware_err < 0.1 * hold_err
    assert aware_err < 0.2 * naive_err


def test_disabled_is_a_pass_through():
    s = config.load_settings()
    est = StateEstimator.from_settings(s, Vehicle.nominal(s))
    eta, nu = np.arange(6.0) * 0.1, np.arange(6.0) * 0.01
    eta_h, nu_h, eta_dot = est.step(0, eta, nu)
    assert np.array_equal(eta_h[0], eta) and np.array_equal(nu_h[0], nu)
    from auv_ppsmc.core.frames import jacobian
    assert np.allclose(eta_dot[0], jacobian(eta) @ nu)


def test_batch_rows_are_independent_filters():
    s = config.load_settings(overrides=ASSUMED)
    nominal = Vehicle.nominal(s)
    rng = np.random.default_rng(0)
    eta = rng.normal(size=(3, 50, 6)) * 0.01 + np.array([1, 2, 3, 0.1, 0.2, 0.3])
    nu = rng.normal(size=(3, 50, 6)) * 0.01
    tau = rng.normal(size=(3, 50, 6))
    batch = StateEstimator.from_settings(s, nominal)
    for k in range(50):
        out_b = batch.step(k, eta[:, k], nu[:, k], tau[:, k])
    for b in range(3):
        single = StateEstimator.from_settings(s, nominal)
        for k in range(50):
            out_s = single.step(k, eta[b, k], nu[b, k], tau[b, k])
        for o_b, o_s in zip(out_b, out_s):
            assert np.allclose(o_b[b], o_s[0], rtol=1e-12, atol=1e-15)


@given(st.lists(st.sampled_from(['tick', 'no wrench', 'restart']), min_size=5, max_size=40),
       st.integers(0, 2 ** 32 - 1))
def test_one_sample_path_is_the_batch_path_bit_for_bit(events, seed):
    """step_one (floats, the observer node's real-time path) gives what step gives, to the
    bit, through ticks without a wrench and restarts (k = 0); with latency and held values,
    so that its buffers matter."""
    s = config.load_settings([config.resolve_config('vehicle'),
                              config.resolve_config('sensors_typical')])
    nominal = Vehicle.nominal(s)
    rng = np.random.default_rng(seed)
    batch, one = StateEstimator.from_settings(s, nominal), StateEstimator.from_settings(s, nominal)
    k = 0
    for event in events:
        k = 0 if event == 'restart' else k + 1
        eta = rng.normal(size=6) * 0.1 + np.array([1, 2, 3, 0.1, 0.2, 0.3])
        nu, tau = rng.normal(size=6) * 0.1, rng.normal(size=6) * 10
        tau = None if event == 'no wrench' else tau
        want = batch.step(k, eta, nu, tau)
        got = one.step_one(k, eta.tolist(), nu.tolist(), None if tau is None else tau.tolist())
        for w, g in zip(want, got):
            assert type(g) is list and np.array_equal(w[0], np.array(g))


@pytest.mark.parametrize('name', ['vehicle'])
def test_vehicle_gains_load(name):
    g = EstimatorGains.from_settings(config.load_settings([config.resolve_config(name)]))
    assert g.enabled and g.delays(DT) == (1, 1)
