"""Compile (or load from numba's cache) every kernel the simulator and the nodes call, once.

``python -m auv_ppsmc.core.warm`` after an install or an edit of the core: otherwise the first
run compiles them, in every node process at once (about 15 s of CPU each on a 2-core machine).
``.ci/setup.sh`` runs it for the installed copy and for the source tree; on a Jazzy install run
it once after ``colcon build`` (from the workspace, with ``install/setup.bash`` sourced).
"""

import sys
import time

import numpy as np

#: Configurations whose runs reach every kernel: the default's three laws; the estimator and
#: the sensor model (vehicle.yaml + sensors_typical); the T200 thrusters (bluerov2_heavy).
CONFIGURATIONS = (('default',), ('vehicle', 'sensors_typical'), ('bluerov2_heavy',))


def compile_kernels(configurations=CONFIGURATIONS):
    """Run a short simulation of each configuration with each law, and the per-sample calls
    the nodes make; returns the seconds it took."""
    from auv_ppsmc import config
    from auv_ppsmc.core import frames
    from auv_ppsmc.core.allocation import Allocator
    from auv_ppsmc.core.controllers import make_controller
    from auv_ppsmc.core.observer import Aftsmdo, ObserverGains
    from auv_ppsmc.core.simulate import ClosedLoop, simulate
    start = time.perf_counter()
    for names in configurations:
        settings = config.load_settings([config.resolve_config(n) for n in names])
        for law in ('ppsmc', 'smc', 'asofntsmc'):
            simulate(settings, controller=law, duration=0.05)
        loop = ClosedLoop(settings)
        x = loop.initial_state()
        eta, nu, z = x[:6], x[6:], np.zeros(6)
        loop.plant.step(0.0, x, z, 0.01)
        loop.plant.lumped_disturbance(0.0, x, z, loop.nominal)
        loop.plant.earth_acceleration(0.0, x, z)
        v = loop.nominal
        v.body_force_from_earth_acceleration(eta, nu)
        v.earth_acceleration_from_body_force(eta, nu)
        v.nominal_earth_acceleration(eta, nu, z)
        v.body_wrench_for(eta, nu, nu)
        v.body_acceleration(eta, nu, nu)
        frames.jacobian(eta)
        frames.jacobian_inv(eta)
        frames.jacobian_dot(eta, nu)
        allocator = Allocator.from_settings(settings)
        allocator.allocate(z)
        allocator.allocate_one(z.tolist())                    # the allocator node's call
        observer = Aftsmdo(ObserverGains.from_settings(settings))
        observer.reset(z)
        observer.step_measured(0.01, np.zeros((5, 6)), v.model)    # the observer node's call
        law = make_controller(settings, v)
        if hasattr(law, 'step_packed'):                  # the controller node's per-tick call
            packed = np.zeros((6, 6))
            packed[0] = eta
            law.step_packed(0.0, 0.01, packed, True)
    return time.perf_counter() - start


def main():
    seconds = compile_kernels()
    print(f'auv_ppsmc: kernels compiled or loaded in {seconds:.1f} s', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
