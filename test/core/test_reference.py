"""References: the helix at one time in floats (the reference node's path) and as arrays."""

from hypothesis import given, settings, strategies as st
import numpy as np

from auv_ppsmc import config
from auv_ppsmc.core.reference import Helix, make_reference


@settings(max_examples=200, deadline=None)
@given(t=st.floats(0.0, 1e4), yaw_rate=st.floats(-1.0, 1.0))
def test_helix_at_gives_the_floats_of_the_array_call(t, yaw_rate):
    """Helix.at(t) (no numpy) equals Helix(t) and one row of Helix over an array, bit for bit."""
    helix = Helix(yaw_rate=yaw_rate)
    rows = helix.at(t)
    assert all(len(r) == 6 and all(type(v) is float for v in r) for r in rows)
    for got, want in zip(rows, helix(t)):
        assert got == want.tolist()
    for got, want in zip(rows, helix(np.array([0.0, t]))):
        assert got == want[1].tolist()


def test_the_default_reference_is_the_papers_helix():
    ref = make_reference(config.load_settings())
    eta_d, eta_d_dot, eta_d_ddot = ref.at(0.0)
    assert eta_d == [0.0, 2.0, 3.0, 0.0, 0.4, 0.0]       # x_d = 2 sin 0, y_d = 2 cos 0, z_d 3
    assert np.allclose(eta_d_dot, [0.4, 0.0, 0.1, 0.0, 0.0, 0.2])     # r w cos 0, yaw rate
    assert np.allclose(eta_d_ddot, [0.0, -0.08, 0.0, 0.0, 0.0, 0.0])  # -r w^2 cos 0
