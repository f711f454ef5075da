"""The ``plant_sim`` node: the simulated vehicle (the true model, disturbances, RK4) and the clock.

Subscribes: ``/auv/thrusters/command`` (u), ``/auv/wrench_achieved`` (B u and its stamp);
``/diagnostics`` until the start (the peers' ``ready``).
Publishes: ``/clock`` (lock-step), ``/auv/pose`` + ``/auv/twist`` (the measured state:
``core.navigation``), ``/auv/sim/state`` (the true state), ``/auv/sim/true_disturbance``
(analysis), ``/auv/sim/done`` (latched, the ticks run).
Parameters: ``rate_hz duration_s plant. vehicle. uncertainty. initial. disturbance. noise.
sensors. thrusters. faults.``, ``sim_time_origin`` (1.0 s), ``tick_timeout_s`` (10 s), and
the :class:`~auv_ppsmc.ros.graph_node.GraphNode` ones.
Diagnostics: ``ticks``, ``run_wall_s``, ``missed_periods``, ``latency_ms_p50/p99/max``
(the state's stamp to the achieved wrench's reception), ``period_ms_*``,
``jitter_ms_p99/max``, ``fault_active``.
Modes: lock-step: tick k+1 starts when the answer to tick k is in (``simulate`` step for step);
real time: a steady timer publishes the state, the plant integrates exactly the wall time
that passed with each thrust applied from its arrival (its inputs taken at each tick, with the
middleware's reception times: only the timer wakes the node). Details: docs/node_graph.md.
"""

from collections import deque
import math
from operator import mul
import struct
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, UInt64

from auv_ppsmc.config import AXES
from auv_ppsmc.core.allocation import Allocator, ThrusterFault
from auv_ppsmc.core.plant import Plant
from auv_ppsmc.core.navigation import NavigationSensor
from auv_ppsmc.core.vehicle import Vehicle
from auv_ppsmc.ros.convert import (array_bytes, array_label, eta_to_pose, pose_bytes,
                                   vec6_bytes, vec6_of)
from auv_ppsmc.ros import validate, wire
from auv_ppsmc.ros.node_util import Diagnostics, run
from auv_ppsmc.ros.durations import DurationHistogram
from auv_ppsmc.ros.graph_node import GraphNode
from auv_ppsmc.ros.topics import DATA_DEPTH, latched_qos, RECORDER, tick_stamp_ns

GROUPS = ['rate_hz', 'duration_s', 'plant.', 'vehicle.', 'uncertainty.', 'initial.',
          'disturbance.', 'noise.', 'sensors.', 'thrusters.', 'faults.']
_PACK6 = struct.Struct('6d').pack_into
STATE_LABEL = array_label('state', list(AXES) + ['u', 'v', 'w', 'p', 'q', 'r'])
MODEL_GROUPS = ('plant', 'vehicle', 'uncertainty', 'disturbance')


class PlantSimNode(GraphNode):
    """The simulated vehicle; in lock-step it also drives simulated time."""

    def __init__(self, **node_kwargs):
        super().__init__('plant_sim', GROUPS, **node_kwargs)
        origin = self.declare_parameter('sim_time_origin', 1.0, ParameterDescriptor(
            description='Sim time of tick 0 (s, > 0).', read_only=True)).value
        if not origin > 0:
            raise ValueError('sim_time_origin must be > 0 (sim time 0 means "no clock yet")')
        self.origin_ns = int(round(origin * 1e9))
        self.tick_timeout_s = self.declare_parameter('tick_timeout_s', 10.0, ParameterDescriptor(
            description='Lock-step: end the run when a tick gets no answer for this long '
                        '(wall-clock s).', read_only=True)).value
        self._build(self.settings)
        self.sensor = NavigationSensor.from_settings(self.settings)
        self.x = np.concatenate([self.settings['initial.eta'], self.settings['initial.nu']])
        self._warm_up()
        self.k = 0
        self.stamp = None
        self.running = self.finished = False
        self.u_queue = deque(maxlen=DATA_DEPTH)       # lock-step: thrusts not yet applied
        self.achieved = {}
        self.held = (np.zeros(self.b.shape[1]), None)     # real time: (u, steady ns)
        self.recent_stamps = deque(maxlen=50)
        self.period = DurationHistogram()     # real time: the timer's periods ...
        self.jitter = DurationHistogram()     # ... and |period - dt|
        self.last_timer_ns = None
        self.first_timer_ns = None       # real time: steady time of the first state
        self.x_ns = None                 # real time: steady time the state x is at
        self._held_wrench = (None, None)  # real time: (key, B u) of the held thrust
        self.tick_wall = None
        self.peers_ready = set()
        self.peers_sim_time = {}
        self.peers = tuple(n for n in self.wait_for if n not in (RECORDER, self.get_name()))
        self.timer = self.peer_timer = None
        if self.lockstep:
            self.pub_clock = self.publisher('clock', Clock)
        self.pub_state = self.publisher('state', Float64MultiArray)
        self.pub_pose = self.publisher('pose', PoseStamped)
        self.pub_twist = self.publisher('twist', TwistStamped)
        self.pub_theta = self.publisher('true_disturbance', WrenchStamped)
        self.pub_done = self.publisher('done', UInt64, latched_qos())
        poll = not self.lockstep          # real time: taken at each tick, waking nobody
        self.subscribe('thrust', Float64MultiArray, self.on_thrust, poll=poll)
        self.subscribe('wrench_achieved', WrenchStamped, self.on_achieved, poll=poll)
        self.diag_sub = self.create_subscription(DiagnosticArray, '/diagnostics',
                                                 self.on_diagnostics, 50)
        self.create_timer(0.5, self.housekeeping, clock=self.steady)
        self.diag.set_value('ticks', 0)
        self.start_barrier()

    def _warm_up(self):
        """Each core function once (numba compiles it now, not on the first tick)."""
        tau = np.zeros(6)
        self.plant.step(0.0, self.x, tau, self.dt, self.settings['plant.substeps'])
        theta = self.plant.lumped_disturbance(0.0, self.x, tau, self.nominal)
        self.nominal.body_force_from_earth_acceleration(self.x[:6], theta)
        pose_bytes(self.x[:6], 0)
        eta_to_pose(self.x[:6], 0)

    # --- parameters --------------------------------------------------------------------------

    def check_settings(self, settings):
        Plant.from_settings(settings)
        Vehicle.nominal(settings)
        Allocator.from_settings(settings)
        NavigationSensor.from_settings(settings)

    def _build(self, settings):
        self.plant = Plant.from_settings(settings)
        self.nominal = Vehicle.nominal(settings)
        allocator = Allocator.from_settings(settings)
        self.b = allocator.b
        self.b_rows = self.b.tolist()            # held_wrench's floats
        self.failed = np.asarray(settings['thrusters.failed'], bool)
        self.fault = ThrusterFault.from_settings(settings)
        self.within_limits = allocator.within_limits
        self.n_ticks = int(round(settings['duration_s'] / self.dt))
        self.substeps = settings['plant.substeps']           # per tick: no settings lookup
        self.end_ns = settings['duration_s'] * 1e9 - self.dt * 0.5e9   # real time's last tick

    def on_settings(self, settings):
        old = self.sensor_settings if hasattr(self, 'sensor_settings') else None
        self._build(settings)
        noise = self._sensor_settings(settings)
        if old is not None and noise != old:
            self.sensor = NavigationSensor.from_settings(settings)
        self.sensor_settings = noise
        if not self.running and not self.finished:
            self.x = np.concatenate([settings['initial.eta'], settings['initial.nu']])

    # --- start barrier -----------------------------------------------------------------------

    def on_diagnostics(self, msg):
        for status in msg.status:
            if status.name not in self.peers:
                continue
            values = {kv.key: kv.value for kv in status.values}
            if values.get('ready') == 'True':
                self.peers_ready.add(status.name)
            self.peers_sim_time[status.name] = values.get('sim_time') == 'True'

    def clock_readers_needed(self):
        """Readers of /clock to wait for: the recorder, and every node on sim time (its rclpy
        TimeSource subscribes), plant_sim itself included. Counting only the recorder would
        let a node's TimeSource reader stand in for a recorder not matched yet."""
        return ((RECORDER in self.wait_for) + sum(self.peers_sim_time.values())
                + bool(self.sim_time))

    @staticmethod
    def _sensor_settings(settings):
        return dict(settings.group('noise'), **settings.group('sensors'))

    def on_started(self):
        self.sensor_settings = self._sensor_settings(self.settings)
        self.peer_timer = self.create_timer(0.02, self._check_peers, clock=self.steady)

    def _check_peers(self):
        if self.running or self.finished:
            return          # rclpy 7.1.6's EventsExecutor can fire a timer destroyed in its
        missing = [n for n in self.peers if n not in self.peers_ready]  # own callback again
        if not missing and self.lockstep:
            have, need = self.pub_clock.get_subscription_count(), self.clock_readers_needed()
            if have < need:
                missing.append(f'/clock ({have}/{need})')
        self.diag.set_value('waiting_for', ', '.join(missing))
        if missing:
            return
        self.peer_timer.cancel()
        self.destroy_timer(self.peer_timer)
        self.peer_timer = None
        self.destroy_subscription(self.diag_sub)     # the barrier was its only use
        self.begin()

    def running_message(self):
        if self.finished:
            return f'done: {self.k + 1} ticks'
        if self.running:
            return f'running, tick {self.k}'
        return 'waiting for the start barrier'

    def begin(self):
        self.running = True
        self.begin_wall = time.monotonic()
        self.get_logger().info(f'start: {self.n_ticks + 1} ticks of {self.dt * 1e3:g} ms, '
                               f'{"lock-step" if self.lockstep else "real time"}')
        self.refresh_status()
        if self.lockstep:
            self.publish_tick()
        else:
            self.timer = self.create_timer(self.dt, self.on_timer, clock=self.steady)

    # --- one tick ----------------------------------------------------------------------------

    def publish_state(self, stamp, x=None):
        """Pose and twist (the critical path), then the true state (state k: the sensor model
        counts states); ``x``: the state as floats, when the caller has it."""
        self.stamp = stamp
        self.recent_stamps.append(stamp)
        x = self.x.tolist() if x is None else x
        if self.sensor.active:
            eta_m, nu_m = self.sensor.measure_one(self.k * self.dt, self.x)
        else:                           # exact navigation: the true state (as measure gives)
            eta_m, nu_m = x[:6], x[6:]
        self.send('pose', self.pub_pose, pose_bytes(eta_m, stamp))
        self.send('twist', self.pub_twist, vec6_bytes(nu_m, stamp))
        self.send('state', self.pub_state, array_bytes(x, STATE_LABEL))
        self.diag.set_value('ticks', self.k + 1)

    def publish_tick(self):
        """Lock-step: clock, then the state of tick k."""
        stamp = tick_stamp_ns(self.origin_ns, self.k, self.dt)
        self.send('clock', self.pub_clock, wire.encode_clock(stamp))
        self.publish_state(stamp)
        self.tick_wall = time.monotonic()

    def applied_wrench(self, u, achieved=None):
        """The wrench the thrusts u produce: B u' with the plant's failed thrusters zeroed.

        When every thruster failed in the plant already has u = 0 (the allocator knows the
        failures), the allocator's own B u (``achieved``) is used unchanged: it is the product
        ``Allocator.allocate`` formed, bit for bit, as in ``simulate``.
        """
        failed = self.failed_now()
        u_eff = np.where(failed, 0.0, u)
        product = u_eff @ self.b.T
        if achieved is None or not np.array_equal(u_eff, u):
            return product
        scale = 1.0 + float(np.max(np.abs(product)))
        if not np.allclose(product, achieved, rtol=0.0, atol=1e-9 * scale):
            self.diag.increment('achieved_mismatch')        # not B u: a pairing problem
            return product
        return np.asarray(achieved, float)

    def scenario_time(self):
        """Time of the state x: ``k dt`` in lock-step, the wall time since the first state in
        real time."""
        if self.lockstep or self.x_ns is None:
            return self.k * self.dt
        return (self.x_ns - self.first_timer_ns) * 1e-9

    def failed_now(self):
        """Thrusters producing nothing from the state's time on (failed, or the scheduled
        fault once due)."""
        if self.fault is None:
            return self.failed
        t = self.scenario_time()
        failed = self.fault.plant_failed(self.failed, t)
        if failed[self.fault.index] and not self.diag.value('fault_active', False):
            self.diag.set_value('fault_active', True)
            self.get_logger().warn(f'thruster {self.fault.index} fails at t = '
                                   f'{t:.3f} s (faults.thruster)')
        return failed

    def publish_disturbance(self, t, x, stamp, tau_applied):
        """Theta of state x (time t) with the wrench applied from it on (or a callable giving
        it), stamped like it (an analysis topic: every ``analysis_period_ticks`` ticks in real
        time)."""
        if not self.analysis_due('true_disturbance'):
            return
        if callable(tau_applied):
            tau_applied = tau_applied()
        theta = self.plant.lumped_disturbance(t, x, tau_applied, self.nominal)
        force = self.nominal.body_force_from_earth_acceleration(x[:6], theta).tolist()
        if math.isfinite(sum(force)):
            self.send('true_disturbance', self.pub_theta, vec6_bytes(force, stamp))
        else:
            self.diag.increment('nonfinite_output')

    def advance(self, u, achieved):
        """Lock-step: the answer for tick k is in; start tick k + 1, then publish Theta_k."""
        tau_applied = self.applied_wrench(u, achieved)
        k, x, stamp = self.k, self.x, self.stamp
        t = k * self.dt
        if k >= self.n_ticks:
            self.publish_disturbance(t, x, stamp, tau_applied)
            self.finish('scenario complete')
            return
        x_next = self.plant.step(t, x, tau_applied, self.dt, self.settings['plant.substeps'])
        if not np.all(np.isfinite(x_next)):
            self.publish_disturbance(t, x, stamp, tau_applied)
            self.finish(f'state non-finite after tick {k}', Diagnostics.ERROR)
            return
        self.x, self.k = x_next, k + 1
        self.publish_tick()
        self.publish_disturbance(t, x, stamp, tau_applied)

    def on_timer(self):
        """Real time: integrate up to now (exactly the wall time that passed, with the thrust as
        it arrived), publish the state stamped now."""
        if not self.running:
            return                     # the timer fired once more after finish() destroyed it
        now = time.monotonic_ns()      # the steady clock's time base
        if self.last_timer_ns is not None:
            period, nominal = now - self.last_timer_ns, self.dt * 1e9
            self.period.add(period)
            self.jitter.add(abs(period - round(nominal)))
            missed = int(round(period / nominal)) - 1
            if missed > 0:
                self.diag.increment('missed_periods', missed)
            self.k += 1
        else:
            self.first_timer_ns = self.x_ns = now
        self.last_timer_ns = now
        self.poll_inputs()             # the thrusts that came, each from its arrival on
        self.integrate_to(now)
        x = self.x.tolist()
        if not math.isfinite(sum(x)):                    # every element (no numpy operation)
            self.finish(f'state non-finite at t = {self.scenario_time():.3f} s', Diagnostics.ERROR)
            return
        self.publish_state(self.now_ns(), x)
        self.publish_disturbance(self.scenario_time(), self.x, self.stamp,
                                 lambda: self.applied_wrench(self._held_at(now)))
        if now - self.first_timer_ns >= self.end_ns:
            self.finish('scenario complete')

    def integrate_to(self, steady_ns):
        """Real time: advance x from its time to ``steady_ns`` with the thrust held over that
        interval (piecewise: zero from the moment the held thrust goes stale), in RK4 steps no
        longer than ``dt / plant.substeps``."""
        u, received = self.held
        expiry = None if received is None else received + self.stale_ns
        while self.x_ns < steady_ns:
            end = steady_ns if expiry is None or expiry <= self.x_ns else min(steady_ns, expiry)
            live = received is not None and (expiry is None or self.x_ns < expiry)
            h = (end - self.x_ns) * 1e-9
            substeps = max(1, math.ceil(h / self.dt * self.substeps - 1e-9))
            self.x = self.plant.step(self.scenario_time(), self.x, self.held_wrench(live), h,
                                     substeps)
            self.x_ns = end

    def held_wrench(self, live=True):
        """Real time: the wrench of the held thrust (zero when not ``live``), computed once per
        thrust and failure state (in floats: no numpy operation on the per-tick path)."""
        u, received = self.held
        failed = self.failed_now()
        key = (received if live else None, failed.tobytes())     # one thrust: its arrival
        if self._held_wrench[0] != key:
            wrench = np.zeros(6)
            if live:
                used, off = u.tolist(), failed.tolist()
                if any(off):
                    used = [0.0 if f else x for x, f in zip(used, off)]
                _PACK6(wrench, 0, *[sum(map(mul, row, used)) for row in self.b_rows])
            self._held_wrench = (key, wrench)
        return self._held_wrench[1]

    def _held_at(self, steady_ns):
        """Real time: the thrust held at steady time ``steady_ns`` (zero once stale)."""
        u, received = self.held
        if received is None or steady_ns - received > self.stale_ns:
            return np.zeros_like(u)
        return u

    def finish(self, why, level=Diagnostics.OK):
        self.running = False
        self.finished = True
        if self.timer is not None:
            self.timer.cancel()
            self.destroy_timer(self.timer)
            self.timer = None
        ticks = self.k + 1
        self.diag.set_value('run_wall_s', f'{time.monotonic() - self.begin_wall:.3f}')
        self.send('done', self.pub_done, UInt64(data=ticks))
        if level != Diagnostics.OK:
            self.set_fault('end', level, why)
        self.get_logger().info(f'done after {ticks} ticks: {why}')
        self.update_statistics()
        self.refresh_status()
        self.diag.publish(force=True)

    # --- inputs ------------------------------------------------------------------------------

    def on_thrust(self, sample):
        values = sample[1]                       # floats: checked without numpy
        if len(values) != self.b.shape[1]:
            self.drop('thrust', validate.LENGTH)
            return
        if not self.within_limits(values):
            self.drop('thrust', validate.THRUST_LIMIT)
            return
        u = np.array(values)
        if self.lockstep:
            self.u_queue.append(u)
            self.try_advance()
        else:
            now = time.monotonic_ns()
            if self.received_ns is not None:     # polled: its arrival, on the steady clock
                now = min(now, self.received_ns - (time.time_ns() - now))
            if self.running and self.x_ns is not None:
                self.integrate_to(now)           # the previous thrust up to its arrival
            self.held = (u, now)

    def on_achieved(self, sample):
        stamp = sample.stamp_ns
        if not self.lockstep:
            if stamp in self.recent_stamps:
                self.note_latency(stamp)
            return
        self.achieved[stamp] = vec6_of(sample)
        if len(self.achieved) > DATA_DEPTH:
            del self.achieved[min(self.achieved)]
        self.try_advance()

    def try_advance(self):
        if not self.running or self.stamp not in self.achieved or not self.u_queue:
            return
        achieved = self.achieved.pop(self.stamp)
        self.achieved.clear()
        self.advance(self.u_queue.popleft(), achieved)
        if self.has_fault('dropped'):
            self.refresh_status()

    # --- housekeeping ------------------------------------------------------------------------

    def housekeeping(self):
        """Twice a second: tick timeout (lock-step), statistics, status."""
        waiting = self.running and self.lockstep and self.tick_wall is not None
        if waiting and time.monotonic() - self.tick_wall > self.tick_timeout_s:
            self.finish(f'no thrust answer for tick {self.k} within {self.tick_timeout_s:g} s',
                        Diagnostics.ERROR)
        self.update_statistics()
        self.refresh_status()

    def update_statistics(self):
        period, jitter, diag = self.period, self.jitter, self.diag
        if len(period):
            diag.set_value('period_ms_p50', f'{period.percentile_ms(50):.4f}')
            diag.set_value('period_ms_p99', f'{period.percentile_ms(99):.4f}')
            diag.set_value('period_ms_max', f'{period.max_ms:.4f}')
            diag.set_value('period_samples', len(period))
            diag.set_value('jitter_ms_p99', f'{jitter.percentile_ms(99):.4f}')
            diag.set_value('jitter_ms_max', f'{jitter.max_ms:.4f}')


#: The node class of this module (the container and the tooling make it by name).
NODE = PlantSimNode


def main(args=None):
    return run(PlantSimNode, args)


if __name__ == '__main__':
    sys.exit(main())
