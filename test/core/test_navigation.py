"""The navigation sensor model: each error term per channel, seeded, batched."""

import numpy as np
import pytest

from auv_ppsmc import config
from auv_ppsmc.core.navigation import GROUPS, NavigationSensor, SensorSpec

DT = 0.01


def spec(**figures):
    """A SensorSpec with the given per-channel figures (scalars broadcast), zero elsewhere."""
    base = SensorSpec.exact()
    values = {k: np.broadcast_to(np.asarray(v, float), (12,)).copy()
              for k, v in figures.items()}
    return SensorSpec(**{**base.__dict__, **values})


def ramp(n, batch=1, slope=0.01):
    """True states x_k = slope * k on every channel, (n, batch, 12)."""
    k = np.arange(n, dtype=float)[:, None, None]
    return np.broadcast_to(slope * k, (n, batch, 12)).copy()


def deliver(sensor, xs):
    out, fresh = [], []
    for k, x in enumerate(xs):
        eta, nu = sensor.measure(k * DT, x)
        out.append(np.concatenate([eta, nu], -1))
        fresh.append(sensor.fresh.copy())
    return np.array(out), np.array(fresh)


def test_exact_by_default():
    s = config.load_settings()
    sensor = NavigationSensor.from_settings(s)
    assert not sensor.active
    x = np.arange(12.0)
    eta, nu = sensor.measure(0.0, x)
    assert np.array_equal(eta, x[:6]) and np.array_equal(nu, x[6:])


def test_white_noise_std_seeded_and_reproducible():
    std = np.linspace(0.001, 0.012, 12)
    xs = np.zeros((4000, 1, 12))
    a, _ = deliver(NavigationSensor(spec(noise_std=std), DT, seed=3), xs)
    b, _ = deliver(NavigationSensor(spec(noise_std=std), DT, seed=3), xs)
    c, _ = deliver(NavigationSensor(spec(noise_std=std), DT, seed=4), xs)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.allclose(a[:, 0].std(axis=0), std, rtol=0.06)
    assert np.allclose(a[:, 0].mean(axis=0), 0.0, atol=4 * std / np.sqrt(4000))


def test_latency_is_whole_ticks_per_channel():
    latency = np.array([0.0, 0.01, 0.02, 0.05, 0.004, 0.016] * 2)   # 0, 1, 2, 5, 0, 2 ticks
    sensor = NavigationSensor(spec(latency_s=latency), DT)
    xs = ramp(30)
    out, fresh = deliver(sensor, xs)
    d = np.rint(latency / DT).astype(int)
    for c in range(12):
        expected = np.maximum(np.arange(30) - d[c], 0) * 0.01      # held first sample before
        assert np.allclose(out[:, 0, c], expected), c
    assert fresh.all()


def test_quantisation_steps():
    q = np.array([0.001, 0.01, 0.1, 1.745e-4, 0.0, 0.5] * 2)
    sensor = NavigationSensor(spec(quantization=q, noise_std=0.003), DT, seed=2)
    out, _ = deliver(sensor, ramp(200, slope=0.0037))
    for c in range(12):
        if q[c] > 0:
            ratio = out[:, 0, c] / q[c]
            assert np.allclose(ratio, np.round(ratio), atol=1e-9), c
    assert np.max(np.abs(out[:, 0, 4] - 0.0037 * np.arange(200))) < 0.02   # q = 0: raw


def test_update_period_holds_between_samples():
    period = np.array([0.0] * 6 + [0.2] * 3 + [0.05] * 3)           # DVL 5 Hz, rates 20 Hz
    sensor = NavigationSensor(spec(update_period_s=period), DT)
    out, fresh = deliver(sensor, ramp(100))
    k = np.arange(100)
    assert np.array_equal(fresh[:, 0, 6], k % 20 == 0)
    assert np.array_equal(fresh[:, 0, 9], k % 5 == 0)
    assert np.allclose(out[:, 0, 6], (k // 20) * 20 * 0.01)
    assert np.allclose(out[:, 0, 0], k * 0.01) and fresh[:, 0, 0].all()


def test_dropouts_hold_the_last_value_in_groups_with_the_stated_duty():
    p, duration = 0.01, 0.2                 # outage starts on 1 % of ticks, lasts 20 ticks
    sensor = NavigationSensor(spec(dropout_probability=p, dropout_duration_s=duration), DT,
                              seed=5)
    n = 40000
    xs = ramp(n, batch=2)
    out, fresh = deliver(sensor, xs)
    stale = ~fresh[1:]
    # stationary outage share of the two-state chain: p / (p + dt / duration)
    share = p / (p + DT / duration)
    assert abs(stale.mean() - share) < 0.03
    # a stale channel holds exactly the previous delivered value
    held = out[1:][stale]
    prev = out[:-1][stale]
    assert np.array_equal(held, prev)
    # channels of one physical sensor drop together, different sensors independently
    for g in range(5):
        members = np.flatnonzero(GROUPS == g)
        for c in members[1:]:
            assert np.array_equal(stale[..., c], stale[..., members[0]])
    assert not np.array_equal(stale[..., 0], stale[..., 6])
    # the runs of a batch draw independently
    assert not np.array_equal(stale[:, 0], stale[:, 1])


def test_biases_constant_turn_on_and_random_walk():
    walk = 0.003
    sensor = NavigationSensor(spec(bias=0.5, bias_std=0.1, bias_walk=walk), DT, seed=9)
    runs = 400
    n = 500
    out, _ = deliver(sensor, np.zeros((n, runs, 12)))
    turn_on = out[0, :, 0]
    assert abs(turn_on.mean() - 0.5) < 4 * 0.1 / np.sqrt(runs)
    assert abs(turn_on.std() - 0.1) < 0.015
    drift = out[-1, :, 0] - out[0, :, 0]
    expected = walk * np.sqrt((n - 1) * DT)
    assert abs(drift.std() - expected) / expected < 0.12


def test_bias_bound_and_white_std_figures():
    s = spec(noise_std=0.003, quantization=0.012, bias=-0.01, bias_std=0.004, bias_walk=0.001)
    assert np.allclose(s.white_std(), np.sqrt(0.003 ** 2 + 0.012 ** 2 / 12))
    bound = s.bias_bound(100.0)
    assert np.allclose(bound, 0.01 + 3 * np.hypot(0.004, 0.001 * 10.0))


@pytest.mark.parametrize('name', ['sensors_typical', 'sensors_harsh'])
def test_shipped_sensor_files_load_on_top_of_a_vehicle(name):
    s = config.load_settings([config.resolve_config('vehicle'), config.resolve_config(name)])
    sensor = NavigationSensor.from_settings(s)
    assert sensor.active
    # the sensor file sets only sensors.*
    only = config.read_parameter_file(config.resolve_config(name))
    assert all(k.startswith('sensors.') for k in only)


def test_legacy_noise_parameters_add_in_quadrature():
    s = config.load_settings(overrides=['noise.eta_std=[0.3, 0.0, 0.0, 0.0, 0.0, 0.0]',
                                        'sensors.noise_std=[0.4, 0, 0, 0, 0, 0, 0, 0, 0, 0, '
                                        '0, 0]'])
    assert np.isclose(SensorSpec.from_settings(s).noise_std[0], 0.5)


def test_wrong_batch_is_refused():
    sensor = NavigationSensor(spec(noise_std=0.1), DT)
    sensor.measure(0.0, np.zeros((3, 12)))
    with pytest.raises(ValueError, match='batch'):
        sensor.measure(DT, np.zeros((2, 12)))


def test_a_sensor_started_during_a_run_holds_its_first_sample_over_the_latency():
    sensor = NavigationSensor(spec(latency_s=0.03), DT)            # 3 ticks
    xs = ramp(60)
    out = [np.concatenate(sensor.measure(k * DT, xs[k]), -1) for k in range(40, 60)]
    out = np.array(out)[:, 0, 0]
    assert np.allclose(out[:4], 0.40) and np.allclose(out[4:], (np.arange(44, 60) - 3) * 0.01)


@pytest.mark.parametrize('figures', [
    dict(noise_std=0.01, bias_walk=0.002, quantization=0.001, latency_s=0.02,
         update_period_s=0.03, dropout_probability=0.05, dropout_duration_s=0.05),
    dict(noise_std=0.01),
    dict(latency_s=0.01, dropout_probability=0.1, dropout_duration_s=0.1),
])
def test_one_state_path_is_measure_bit_for_bit(figures):
    """measure_one (lists of floats, plant_sim's path) delivers what measure delivers, to the
    bit, with every error source drawing (the same random numbers in the same order)."""
    xs = np.random.default_rng(3).normal(size=(300, 12))
    batch = NavigationSensor(spec(**figures), DT, seed=11)
    one = NavigationSensor(spec(**figures), DT, seed=11)
    for k, x in enumerate(xs):
        want = np.concatenate(batch.measure(k * DT, x))
        eta, nu = one.measure_one(k * DT, x)
        assert type(eta) is list and type(nu) is list
        assert np.array_equal(want, np.array(eta + nu))
