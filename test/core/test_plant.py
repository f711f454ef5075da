"""Plant.step: the one-sample kernel (the plant node's per-tick call) equals the batch path."""

from hypothesis import given, settings, strategies as st
import numpy as np

from auv_ppsmc import config
from auv_ppsmc.core.plant import Plant

PLANT = Plant.from_settings(config.load_settings())
VALUES = st.lists(st.floats(-2.0, 2.0), min_size=18, max_size=18).map(np.array)


@settings(max_examples=100, deadline=None)
@given(v=VALUES, t=st.floats(0.0, 100.0), dt=st.sampled_from([0.001, 0.01, 0.0137]),
       substeps=st.integers(1, 12))
def test_step_of_one_state_is_the_batch_step_bit_for_bit(v, t, dt, substeps):
    """Without a current, step(x (12,), tau (6,)) takes rk4_one (the disturbance at the stage
    times computed in the kernel): the same bits as step_batch with the Python stage table."""
    x, tau = v[:12].copy(), 40.0 * v[12:]
    one = PLANT.step(t, x, tau, dt, substeps)
    table = PLANT.disturbance_table(PLANT.stage_times(t, dt, substeps))
    batch = PLANT.step_batch(x.reshape(1, 12), tau.reshape(1, 6), dt, substeps, table)
    assert one.shape == (12,) and one.tobytes() == batch[0].tobytes()
