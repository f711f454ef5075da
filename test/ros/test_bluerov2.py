"""The BlueROV2 pieces of the graph: the allocator's ESC pulse widths and the MAVLink driver.

The driver talks to a fake ArduSub started by the test on localhost UDP (pymavlink on both
sides): it answers heartbeats (with its armed flag), streams a known ATTITUDE and
LOCAL_POSITION_NED at 50 Hz, and records every RC_CHANNELS_OVERRIDE and COMMAND_LONG. A probe
node plays the rest of the graph. No test needs a vehicle.
"""

import socket
import threading
import time

from geometry_msgs.msg import PoseStamped, TwistStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray, UInt16MultiArray

from auv_ppsmc import config
from auv_ppsmc.core import frames
from auv_ppsmc.core.thrusters import ThrusterBank
from auv_ppsmc.nodes.allocator import AllocatorNode
from auv_ppsmc.nodes.bluerov2_driver import BlueROV2Driver, mavlink2
from auv_ppsmc.ros import topics
from auv_ppsmc.ros.convert import (array_from_msg, pose_to_eta, stamp_to_ns, twist_to_vec6,
                                   vec6_to_wrench)

pytestmark = pytest.mark.timeout(60)
mavutil = mavlink2()

ATT = dict(roll=0.1, pitch=-0.2, yaw=2.5, rollspeed=0.01, pitchspeed=-0.02, yawspeed=0.03)
POS = dict(x=1.5, y=-2.0, z=3.25, vx=0.2, vy=-0.1, vz=0.05)
THRUSTER_CHANNELS = list(range(9, 17))


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


class FakeArduSub:
    """An ArduSub stand-in: heartbeats, a fixed state at 50 Hz, records what it is sent."""

    def __init__(self, port):
        self.conn = mavutil.mavlink_connection(f'udpout:127.0.0.1:{port}', source_system=1,
                                               source_component=1)
        self.armed = False
        self.overrides, self.commands = [], []
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.loop, daemon=True)
        self.thread.start()

    def loop(self):
        t0 = time.monotonic()
        next_state = next_beat = t0
        while not self.stop.is_set():
            now = time.monotonic()
            boot_ms = int((now - t0) * 1e3)
            if now >= next_beat:
                mode = mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                if self.armed:
                    mode |= mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                self.conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_SUBMARINE,
                                             mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                             mode, 0, mavutil.mavlink.MAV_STATE_ACTIVE)
                next_beat = now + 0.1
            if now >= next_state:
                self.conn.mav.attitude_send(boot_ms, **ATT)
                self.conn.mav.local_position_ned_send(boot_ms, **POS)
                next_state = now + 0.02
            msg = self.conn.recv_match(blocking=True, timeout=0.005)
            if msg is None:
                continue
            kind = msg.get_type()
            with self.lock:
                if kind == 'RC_CHANNELS_OVERRIDE':
                    self.overrides.append((time.monotonic(), tuple(
                        getattr(msg, f'chan{i}_raw') for i in range(1, 19))))
                elif kind == 'COMMAND_LONG':
                    self.commands.append((msg.command, msg.param1, msg.param2))
                    if msg.command == mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                        self.armed = msg.param1 == 1.0
                    self.conn.mav.command_ack_send(msg.command,
                                                   mavutil.mavlink.MAV_RESULT_ACCEPTED)

    def thrusters(self, override):
        return [override[c - 1] for c in THRUSTER_CHANNELS]

    def last_thrusters(self):
        with self.lock:
            return self.thrusters(self.overrides[-1][1]) if self.overrides else None

    def close(self):
        self.stop.set()
        self.thread.join(2.0)
        self.conn.close()


@pytest.fixture
def ardusub():
    port = free_udp_port()
    fake = FakeArduSub(port)
    yield fake, port
    fake.close()


def pwm_array(values):
    return UInt16MultiArray(data=[int(v) for v in values])


def test_driver_meets_the_contract_sends_pwm_and_stops_safely(harness, ardusub):
    fake, port = ardusub
    r = harness(BlueROV2Driver, mavlink_url=f'udpin:127.0.0.1:{port}')
    r.listen('pose', PoseStamped)
    r.listen('twist', TwistStamped)
    # the vehicle state, in the contract's frames, pose and twist with the same stamp
    assert r.spin_until(lambda: len(r.received['pose']) >= 5 and len(r.received['twist']) >= 5)
    poses, twists = r.messages('pose'), r.messages('twist')
    stamps = [stamp_to_ns(m.header.stamp) for m in poses]
    assert stamps == sorted(set(stamps))                          # increasing
    assert [stamp_to_ns(m.header.stamp) for m in twists[:len(poses)]] == stamps[:len(twists)]
    assert all(m.header.frame_id == 'map_ned' for m in poses)
    assert all(m.header.frame_id == 'base_link_frd' for m in twists)
    eta = pose_to_eta(poses[-1])
    want_eta = [POS['x'], POS['y'], POS['z'], ATT['roll'], ATT['pitch'], ATT['yaw']]
    assert np.allclose(eta, want_eta, atol=1e-6)
    r_nb = frames.rotation_zyx(ATT['roll'], ATT['pitch'], ATT['yaw'])
    want_nu = np.concatenate([r_nb.T @ [POS['vx'], POS['vy'], POS['vz']],
                              [ATT['rollspeed'], ATT['pitchspeed'], ATT['yawspeed']]])
    assert np.allclose(twist_to_vec6(twists[-1]), want_nu, atol=1e-6)
    # armed explicitly; zero thrust before any command, the other channels left alone
    assert r.spin_until(lambda: fake.armed and r.node.armed)
    with fake.lock:
        first = fake.overrides[0][1]
    assert fake.thrusters(first) == [1500] * 8
    assert all(first[c - 1] == 65535 for c in range(1, 19) if c not in THRUSTER_CHANNELS)
    # the commanded pulse widths reach their channels
    command = [1600, 1400, 1550, 1450, 1900, 1100, 1700, 1300]
    r.publish('pwm', pwm_array(command))
    assert r.spin_until(lambda: fake.last_thrusters() == command, 5.0)
    # a stale command: 1500 us again
    assert r.spin_until(lambda: fake.last_thrusters() == [1500] * 8, 5.0)
    assert r.node.has_fault('stale')
    # bad commands: zero thrust, counted
    for bad in ([1600] * 7, [1600] * 7 + [2100], [1000] + [1500] * 7):
        r.publish('pwm', pwm_array(command))
        assert r.spin_until(lambda: fake.last_thrusters() == command, 5.0)
        r.publish('pwm', pwm_array(bad))
        assert r.spin_until(lambda: fake.last_thrusters() == [1500] * 8, 5.0)
    assert r.node.diag.value('dropped.pwm', 0) == 3
    # stop: zero thrust, disarm, the channels released
    r.publish('pwm', pwm_array(command))
    assert r.spin_until(lambda: fake.last_thrusters() == command, 5.0)
    with fake.lock:
        n_before = len(fake.overrides)
    r.node.close()
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and (fake.armed or fake.last_thrusters() != [0] * 8):
        time.sleep(0.01)
    assert not fake.armed
    with fake.lock:
        after = [fake.thrusters(o) for _, o in fake.overrides[n_before:]]
        disarms = [c for c in fake.commands if c[0] == 400 and c[1] == 0.0]
    # a copy of the last command sent before the close may still be in flight (UDP); after
    # it: neutral, then the channels released, and nothing else
    stop = after.index([1500] * 8)
    assert all(o == command for o in after[:stop]), after
    assert after[stop:] == [[1500] * 8, [0] * 8] and disarms, after


def test_driver_refuses_lockstep_and_bad_channels(ros_context):
    context = ros_context[0]
    with pytest.raises(ValueError, match='real time'):
        BlueROV2Driver(context=context, connection=object(),
                       parameter_overrides=[Parameter('use_sim_time', value=True)])
    with pytest.raises(ValueError, match='pwm_channels'):
        BlueROV2Driver(context=context, connection=object(), parameter_overrides=[
            Parameter('pwm_channels', value=[1, 2, 3])])


BLUEROV2 = config.resolve_config('bluerov2_heavy')


def t200_params():
    s = config.load_settings([BLUEROV2])
    return {k.replace('.', '__'): v for k, v in s.items() if k.startswith('thrusters.')}


def test_allocator_publishes_pwm_only_with_t200(harness):
    plain = harness(AllocatorNode, lockstep=True)
    assert plain.node.pub_pwm is None                 # the default graph publishes nothing new
    t200 = harness(AllocatorNode, lockstep=True, **t200_params())
    t200.listen('thrust', Float64MultiArray)
    t200.listen('pwm', UInt16MultiArray)
    t200.publish('wrench_command', vec6_to_wrench(np.zeros(6), 1))
    assert t200.spin_until(lambda: t200.pubs['wrench_command'].get_subscription_count() > 0
                           and t200.probe.count_publishers(topics.name('pwm')) > 0)
    bank = ThrusterBank.from_settings(config.load_settings([BLUEROV2]))
    for k, tau in enumerate(([0.0] * 6, [30.0, -10.0, 20.0, 0.5, -0.5, 2.0], [500.0] * 6)):
        t200.publish('wrench_command', vec6_to_wrench(np.array(tau), 10 + k))
        assert t200.spin_until(lambda: len(t200.received['pwm']) == k + 1 and
                               len(t200.received['thrust']) >= k + 1)
        u = array_from_msg(t200.messages('thrust')[k])
        pwm = np.asarray(t200.messages('pwm')[k].data)
        assert np.array_equal(pwm, bank.pulse_widths(u))
        assert np.all((pwm >= 1100) & (pwm <= 1900))
        assert np.allclose(bank.thrusts(pwm), u, atol=bank.curve.max_slope * 0.5 + 1e-9)
    assert np.all(np.asarray(t200.messages('pwm')[0].data) == 1500)
    assert t200.messages('pwm')[0].layout.dim[0].label.startswith('pwm:')


def test_lockstep_graph_with_the_bluerov2_equals_the_offline_run(tmp_path):
    """Six processes on config/bluerov2_heavy.yaml (T200 thrusters): states, thrusts and the
    recorded pulse widths equal the offline simulator's."""
    from auv_ppsmc.core.simulate import simulate
    from auv_ppsmc.ros import graph
    from auv_ppsmc.ros.bag import BagReader
    duration = 1.0
    result = graph.launch([BLUEROV2], duration=duration, bag_dir=tmp_path / 'bag',
                          report=False, run_dir=tmp_path / 'run', timeout=120)
    assert result.exit_status == 0, (result.reason, result.statuses)
    settings = config.load_settings([BLUEROV2]).replace(duration_s=duration)
    offline = simulate(settings)
    messages = {}
    for topic, type_name, data, _ in BagReader(result.bag_path).messages():
        messages.setdefault(topic, []).append(BagReader.deserialize(type_name, data))
    x = np.array([array_from_msg(m) for m in messages[topics.name('state')]])
    np.testing.assert_allclose(x[:, :6], offline['eta'], rtol=0, atol=1e-9)
    u = np.array([array_from_msg(m) for m in messages[topics.name('thrust')]])
    np.testing.assert_allclose(u, offline['u'], rtol=1e-7, atol=1e-7)
    pwm = np.array([m.data for m in messages[topics.name('pwm')]])
    bank = ThrusterBank.from_settings(settings)
    assert pwm.shape == u.shape
    assert np.all(np.abs(pwm.astype(int) - bank.pulse_widths(offline['u'])) <= 1)
