"""A vehicle driver that knows only the documented topic contract closes the loop in real time.

The stand-in driver below plays a real vehicle: it publishes ``/auv/pose`` + ``/auv/twist``
(same stamp, the driver's clock) at 100 Hz and applies the forces of ``/auv/thrusters/command``
(zero-order hold) to a trivially simulated vehicle: each axis a mass-damper ``m a = f - d v`` in
the earth frame (small angles: body = earth), f = B u from the thruster geometry. Nothing of
plant_sim or the core plant is used. reference, observer, controller and allocator run as
subprocesses in real-time mode (``use_sim_time:=false``) with config/default.yaml, plus a hold
reference (two equal waypoints) and a vehicle model without CG offset and quadratic damping,
so the controller's model matches the driver's.
"""

from pathlib import Path
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from std_msgs.msg import Float64MultiArray

from auv_ppsmc.config import load_settings
from auv_ppsmc.core.allocation import allocation_matrix
from auv_ppsmc.ros.convert import array_from_msg, eta_to_pose, vec6_to_twist
from auv_ppsmc.ros.graph import interrupt
from auv_ppsmc.ros.node_util import create_executor

pytestmark = pytest.mark.timeout(120)

REPO = Path(__file__).resolve().parents[2]
DEFAULT = REPO / 'config' / 'default.yaml'
NODES = ('reference', 'observer', 'controller', 'allocator')
OVERRIDES = """/**:
  ros__parameters:
    reference.type: 'waypoints'
    reference.waypoints.points: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    vehicle.r_g: [0.0, 0.0, 0.0]
    vehicle.quadratic_damping: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
"""
START = np.array([0.4, -0.4, 0.3, 0.1, -0.1, 0.2])
RATE = 100.0
RUN_S = 6.0


class Driver:
    """The stand-in vehicle: mass-damper per axis, thrusts held between commands."""

    def __init__(self, node, settings):
        g = settings.group('vehicle')
        self.mass = np.r_[np.full(3, g['mass']) + g['added_mass'][:3],
                          np.asarray(g['inertia']) + g['added_mass'][3:]]
        self.damping = np.asarray(g['linear_damping'])
        self.b = allocation_matrix(settings['thrusters.positions'],
                                   settings['thrusters.directions'])
        self.max_thrust = settings['thrusters.max_thrust']
        self.eta, self.nu = START.copy(), np.zeros(6)
        self.u = np.zeros(self.b.shape[1])
        self.thrusts, self.errors = [], []
        self.node = node
        qos = 100
        self.pose_pub = node.create_publisher(PoseStamped, '/auv/pose', qos)
        self.twist_pub = node.create_publisher(TwistStamped, '/auv/twist', qos)
        node.create_subscription(Float64MultiArray, '/auv/thrusters/command', self.on_thrust,
                                 qos)
        self.timer = None

    def on_thrust(self, msg):
        self.u = array_from_msg(msg)
        self.thrusts.append(self.u.copy())

    def start(self):
        self.timer = self.node.create_timer(1.0 / RATE, self.tick)

    def tick(self):
        dt = 1.0 / RATE
        force = self.b @ self.u
        self.nu = self.nu + dt * (force - self.damping * self.nu) / self.mass
        self.eta = self.eta + dt * self.nu
        stamp = self.node.get_clock().now().nanoseconds
        self.pose_pub.publish(eta_to_pose(self.eta, stamp))
        self.twist_pub.publish(vec6_to_twist(self.nu, stamp))
        self.errors.append(np.linalg.norm(self.eta[:3]))


@pytest.fixture
def nodes(ros_env, tmp_path):
    override = tmp_path / 'hold.yaml'
    override.write_text(OVERRIDES, encoding='utf-8')
    procs = {}
    for name in NODES:
        cmd = [sys.executable, '-m', f'auv_ppsmc.nodes.{name}', '--ros-args',
               '--params-file', str(DEFAULT), '--params-file', str(override),
               '-p', 'use_sim_time:=false', '-r', f'__node:={name}']
        log = open(tmp_path / f'{name}.log', 'w')
        procs[name] = (subprocess.Popen(cmd, env=ros_env, stdout=log, stderr=subprocess.STDOUT),
                       log)
    yield procs, load_settings([str(DEFAULT), str(override)]), tmp_path
    for proc, _ in procs.values():
        interrupt(proc, 15.0)
    codes = {name: proc.returncode for name, (proc, _) in procs.items()}
    for _, log in procs.values():
        log.close()
    assert all(c == 0 for c in codes.values()), codes


def test_driver_speaking_only_the_contract_closes_the_loop(ros_context, nodes):
    context, _ = ros_context
    procs, settings, tmp = nodes
    node = rclpy.create_node('vehicle_driver', context=context)
    executor = create_executor(context)
    executor.add_node(node)
    driver = Driver(node, settings)
    try:
        def graph_up():
            return (node.count_subscribers('/auv/pose') >= 3
                    and node.count_subscribers('/auv/twist') >= 2
                    and node.count_publishers('/auv/thrusters/command') >= 1
                    and driver.pose_pub.get_subscription_count() >= 3)
        deadline = time.monotonic() + 30
        while not graph_up() and time.monotonic() < deadline:
            dead = [n for n, (p, _) in procs.items() if p.poll() is not None]
            assert not dead, (dead, [(tmp / f'{n}.log').read_text() for n in dead])
            executor.spin_once(timeout_sec=0.05)
        assert graph_up(), 'the nodes did not come up'
        time.sleep(0.5)
        driver.start()
        ticks = int(RATE * RUN_S)               # counted in the driver's ticks, not wall time
        hang_guard = time.monotonic() + 60.0
        while len(driver.errors) < ticks and time.monotonic() < hang_guard:
            executor.spin_once(timeout_sec=0.01)
    finally:
        executor.shutdown()
        node.destroy_node()
    assert len(driver.errors) >= ticks, 'the driver did not run its ticks'
    thrusts = np.array(driver.thrusts)
    assert len(thrusts) > 0.5 * ticks, len(thrusts)
    assert thrusts.shape[1] == 8
    assert np.all(np.isfinite(thrusts))
    assert np.all(np.abs(thrusts) <= driver.max_thrust * (1 + 1e-12))
    assert np.any(np.abs(thrusts) > 1.0), 'the controller never commanded a real force'
    errors = np.array(driver.errors)
    first, last = errors[0], errors[-int(0.5 * RATE):].max()
    assert last < 0.6 * first, (first, last)
    assert np.all(np.abs(driver.eta[3:]) < 0.5)
