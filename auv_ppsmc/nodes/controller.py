"""The ``controller`` node: PP-SMC (paper eqs. 47-61), or the SMC / ASOFNTSMC baselines.

Subscribes: ``/auv/pose`` + ``/auv/twist`` (or ``/auv/state_estimate/*`` with the estimator),
``/auv/reference/pose|twist|accel``, ``/auv/disturbance_estimate``.
Publishes: ``/auv/wrench_command`` (tau, stamped like the state), ``/auv/controller/sliding``
(analysis).
Parameters: ``rate_hz duration_s controller. ppsmc. smc. asofntsmc. vehicle. observer.enabled
estimator. stability.`` (the sampled-data check refuses or warns), ``time_origin``, and the
GraphNode ones; a live change keeps the PP-SMC's time origins.
Diagnostics: ``ticks``, ``resets`` (transient restarts), ``stale_events``, ``stop_commands``,
``late_states``, ``funnel_violations``, ``restarts``, ``latency_ms_*``.
Modes: lock-step: every input of tick k joined by stamp; real time: each state with the newest
reference (carried to its stamp) and estimate within the grace time (both taken when the state
is complete: only states wake the node); past it one zero stop command, ERROR, and a
transient restart when data returns. Details: docs/node_graph.md.
"""

from functools import partial
import math
import struct
import sys

from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, WrenchStamped
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from std_msgs.msg import Float64MultiArray

from auv_ppsmc.config import AXES
from auv_ppsmc.core import stability
from auv_ppsmc.core.controllers import make_controller
from auv_ppsmc.core.controllers.ppsmc import NONFINITE, VIOLATED
from auv_ppsmc.core.frames import angles_of_quaternion
from auv_ppsmc.core.vehicle import Vehicle, ZERO6
from auv_ppsmc.ros.convert import array_bytes, array_label, pose_to_eta, vec6_bytes
from auv_ppsmc.ros.node_util import Diagnostics, run, Watchdog
from auv_ppsmc.ros.graph_node import GraphNode
from auv_ppsmc.ros.joins import StampJoin
from auv_ppsmc.ros.topics import scenario_time

GROUPS = ['rate_hz', 'duration_s', 'controller.', 'ppsmc.', 'smc.', 'asofntsmc.', 'vehicle.',
          'observer.enabled', 'estimator.', 'stability.']
#: Entries of the law's ``info`` published on /auv/controller/sliding, when present.
SLIDING_KEYS = ('s1', 'lam', 'zeta', 'zeta_dot', 'l_a', 'l_b', 'h_a', 'h_b', 's', 'violation',
                'restarts')
STATE = ('pose', 'twist')
ESTIMATED_STATE = ('state_pose', 'state_twist')
REFERENCE = ('reference_pose', 'reference_twist', 'reference_accel')
#: Inputs taken when a state is complete rather than on arrival, in real time (the newest is
#: used): their messages do not wake the controller.
POLLED = REFERENCE + ('estimate',)
MSG_TYPES = {'pose': PoseStamped, 'twist': TwistStamped, 'state_pose': PoseStamped,
             'state_twist': TwistStamped, 'reference_pose': PoseStamped,
             'reference_twist': TwistStamped, 'reference_accel': AccelStamped,
             'estimate': WrenchStamped}

_PACK36 = struct.Struct('36d').pack_into      # the six rows of Ppsmc.step_packed's input


def control_loop_check(settings):
    """The controller's part of the sampled-data check (every loop but the observer's):
    (ok, summary)."""
    name = settings['controller.type']
    report = stability.check(settings, controller=name)
    loops = [lp for lp in report.loops if lp.name != 'observer']
    bad = [lp for lp in loops if not lp.ok]
    text = '; '.join(f'{lp.name} radius {lp.spectral_radius:.3f} on {lp.axis} ({lp.detail})'
                     for lp in loops)
    return not bad, f'sampled-data check at {settings["rate_hz"]:g} Hz: {text}'


def controller_check(settings):
    """Refusal reason under policy 'refuse', else None (ParameterBinding extra_check)."""
    ok, text = control_loop_check(settings)
    if not ok and settings['stability.policy'] == 'refuse':
        return f'refused (stability.policy refuse): {text} UNSTABLE'
    return None


def _reference_at(h, eta_d, eta_d_dot, eta_d_ddot):
    """The reference of a stamp ``h`` s earlier carried to the state's stamp by its own rates,
    eta_d + eta_d_dot h + eta_d_ddot h^2 / 2 (h <= the grace time), so that the law does not
    track a reference one period behind (real time; h = 0 in lock-step)."""
    if h == 0.0:
        return eta_d, eta_d_dot, eta_d_ddot
    return (eta_d + h * eta_d_dot + 0.5 * h * h * eta_d_ddot, eta_d_dot + h * eta_d_ddot,
            eta_d_ddot)


_SLIDING_LABELS = {}      # the keys present -> their label (built once)


def sliding_vector(info):
    """(label, values) of the sliding variables in the law's ``info``: six floats per entry
    (a scalar repeated), a non-finite one as 0 (lists: no numpy operation per element)."""
    present, values = [], []
    for key in SLIDING_KEYS:
        if key in info:
            a = np.asarray(info[key], float)
            row = [a.item()] * 6 if a.ndim == 0 else a.reshape(-1).tolist()
            if len(row) != 6:
                row = np.broadcast_to(a, (6,)).tolist()
            values += [x if math.isfinite(x) else 0.0 for x in row]
            present.append(key)
    present = tuple(present)
    label = _SLIDING_LABELS.get(present)
    if label is None:
        label = _SLIDING_LABELS[present] = array_label(
            'sliding', [f'{key}.{axis}' for key in present for axis in AXES])
    return label, values


class ControllerNode(GraphNode):
    """The control law per measured state."""

    def __init__(self, **node_kwargs):
        super().__init__('controller', GROUPS, extra_check=controller_check, **node_kwargs)
        origin = self.declare_parameter('time_origin', -1.0, ParameterDescriptor(
            description='Scenario time origin (s of the stamps); < 0: the first state.',
            read_only=True)).value
        self.origin_ns = int(round(origin * 1e9)) if origin >= 0 else None
        self.law = make_controller(self.settings, Vehicle.nominal(self.settings))
        self.packed = np.zeros((6, 6))   # the PP-SMC's one-call input (Ppsmc.step_packed)
        self._warm_up()
        self.needs_reset = True          # reset(t) at the next tick (first tick, re-entry)
        self.last_restart = np.full(6, -np.inf)   # scenario time of each axis's last restart
        self.funnel_clear_at = None
        self.yaw = self.yaw_d = None
        self.latest = {}                 # real time: input -> (stamp, msg)
        self.late_skipped = 0            # real time: late states skipped since the last command
        self.commanding = False          # real time: a command since the last stop
        self.last_state_stamp = None     # real time: stamp of the newest complete state
        self.join = None
        self._state_keys = self._needed = ()
        self._make_join()
        self.pub_sliding = self.publisher('sliding', Float64MultiArray)
        self.pub_command = self.publisher('wrench_command', WrenchStamped)
        for key, msg_type in MSG_TYPES.items():          # real time: only states wake it
            self.subscribe(key, msg_type, partial(self.on_input, key),
                           poll=not self.lockstep and key in POLLED)
        self._check_stability(self.settings)
        self.watchdog = None
        self.diag.set_value('resets', 0)
        self.start_barrier()

    def _warm_up(self):
        """One step of a throw-away law (numba compiles the kernels now, not at tick 0)."""
        spare = make_controller(self.settings, self.law.vehicle)
        eta = np.asarray(self.settings['initial.eta'], float)
        z = np.zeros(6)
        spare.reset(0.0)
        spare.step(0.0, eta, z, (eta, z, z), z)
        self.law.vehicle.earth_acceleration_from_body_force(eta, z)
        if hasattr(spare, 'step_packed'):
            spare.step_packed(0.0, 0.01, np.zeros((6, 6)), True)
        pose_to_eta(PoseStamped(), psi_hint=0.0)

    @property
    def uses_estimate(self):
        return bool(self.law.uses_estimate and self.settings['observer.enabled'])

    @property
    def state_keys(self):
        """The state inputs: the measured one, or the observer node's estimate."""
        return ESTIMATED_STATE if self.settings['estimator.enabled'] else STATE

    def _join_inputs(self):
        if not self.lockstep:
            return self.state_keys
        return self.state_keys + REFERENCE + (('estimate',) if self.uses_estimate else ())

    def _make_join(self):
        """The join of the inputs the law needs; a live change keeps what is pending (a set
        completed by dropping the estimate is computed at once)."""
        self._state_keys = self.state_keys       # the per-message path reads these two
        self._needed = REFERENCE + (('estimate',) if self.uses_estimate else ())
        if self.join is None:
            self.join = StampJoin(self._join_inputs())
            return
        for stamp, parts in self.join.retarget(self._join_inputs()):
            self.compute(stamp, parts)

    # --- parameters --------------------------------------------------------------------------

    def check_settings(self, settings):
        make_controller(settings, Vehicle.nominal(settings))

    def on_settings(self, settings):
        old = self.law
        self.law = make_controller(settings, Vehicle.nominal(settings))
        if self.law.name == old.name:
            for attr in ('t0', 'w', 'restarts'):
                if hasattr(old, attr):
                    setattr(self.law, attr, getattr(old, attr))
        else:
            self.needs_reset = True
        self._make_join()
        self._check_stability(settings)

    def _check_stability(self, settings):
        ok, text = control_loop_check(settings)
        if ok:
            self.clear_fault('stability')
        else:
            self.set_fault('stability', Diagnostics.WARN, text + ' UNSTABLE')

    # --- inputs ------------------------------------------------------------------------------

    def on_input(self, key, msg):
        stamp = msg.stamp_ns
        if key not in self._state_keys:
            if not self.lockstep:
                self.latest[key] = (stamp, msg)
                return
        elif self.skip_if_late(key, stamp, 'late_states'):
            self.late_skipped += 1       # real time: a state that waited too long is not used
            return
        if key not in self.join.inputs:
            return
        for stamp, parts in self.join.add(key, stamp, msg):
            if not self.lockstep:
                self.feed_watchdog()                                 # a complete state
                self.last_state_stamp = stamp
                parts = self._fresh_inputs(stamp, parts)
                if parts is None:
                    continue
            self.compute(stamp, parts)

    def _fresh_inputs(self, stamp, parts):
        """Real time: the state plus the newest other inputs if fresh, else None (stale)."""
        self.poll_inputs()                   # the reference and estimate that came meanwhile
        latest, oldest = self.latest, stamp - self.stale_ns
        fresh = dict(parts)
        for k in self._needed:
            entry = latest.get(k)
            if entry is None or entry[0] < oldest:
                return self._not_fresh(stamp)
            fresh[k] = entry[1]
        self.clear_fault('inputs')
        return fresh

    def _not_fresh(self, stamp):
        """Real time: an input never seen (WARN, waiting) or stale (ERROR, no command)."""
        never = [k for k in self._needed if k not in self.latest]
        if never:
            self.needs_reset = True
            self.set_fault('inputs', Diagnostics.WARN, 'waiting for ' + ', '.join(never))
            return None
        stale = [k for k in self._needed if stamp - self.latest[k][0] > self.stale_ns]
        self.lose('inputs', 'stale input: ' + ', '.join(stale) + ': no command')
        return None

    def feed_watchdog(self):
        """Real time: a complete state arrived (the watchdog starts with the first one)."""
        if self.watchdog is None:
            self.watchdog = Watchdog(self, self.stale_ns * 1e-9, self.dt, self.state_stale)
        else:
            self.watchdog.feed()

    def state_stale(self):
        """Real time watchdog: no state for the grace time -> ERROR, no command."""
        late = (f' ({self.late_skipped} late states skipped: see late_timeout_periods)'
                if self.late_skipped else '')
        self.lose('state', 'state stale: no command' + late)

    def lose(self, fault, message):
        if not self.has_fault(fault):
            self.diag.increment('stale_events')
        self.needs_reset = True
        self.set_fault(fault, Diagnostics.ERROR, message)
        if self.commanding:
            self.send_stop()

    def send_stop(self):
        """Real time: one zero wrench, so that the allocator outputs zero thrust now rather
        than after its own stale timeout."""
        self.commanding = False
        self.diag.increment('stop_commands')
        self.send('wrench_command', self.pub_command,
                  vec6_bytes(np.zeros(6), self.last_state_stamp + 1))

    # --- the law -----------------------------------------------------------------------------

    def compute(self, stamp, parts):
        if self.origin_ns is None:
            self.origin_ns = stamp
            self.diag.set_value('time_origin_ns', stamp)
        self.clear_fault('state')
        if self.late_skipped:
            self.late_skipped = 0
            self.clear_fault('late')
        t = scenario_time(stamp, self.origin_ns, self.dt)
        pose_key, twist_key = self.state_keys
        pose, reference_pose = parts[pose_key], parts['reference_pose']
        eta = pose.values[:3] + angles_of_quaternion(*pose.values[3:], psi_hint=self.yaw)
        hint = self.yaw_d if self.yaw_d is not None else eta[5]
        eta_d = reference_pose.values[:3] + angles_of_quaternion(*reference_pose.values[3:],
                                                                 psi_hint=hint)
        self.yaw, self.yaw_d = eta[5], eta_d[5]
        estimate = parts.get('estimate') if self.uses_estimate else None
        # real time: the reference is usually the previous tick's (the reference node answers
        # the same state in parallel), carried to the state's stamp by its own rates
        h = 0.0 if self.lockstep else (stamp - reference_pose.stamp_ns) * 1e-9
        if self.needs_reset:
            self.law.reset(t)
            self.needs_reset = False
            if self.diag.value('ticks', 0):
                self.diag.increment('resets')      # a transient restart (not the first start)
        rows = (eta, parts[twist_key].values, eta_d, parts['reference_twist'].values,
                parts['reference_accel'].values)
        due = self.analysis_due('sliding')
        if hasattr(self.law, 'step_packed'):       # PP-SMC: one kernel call
            _PACK36(self.packed, 0, *eta, *rows[1], *eta_d, *rows[3], *rows[4],
                    *(estimate.values if estimate else ZERO6))   # no numpy operation
            tau, code = self.law.step_packed(t, h, self.packed, estimate is not None)
            tau = tau.tolist()
            info = self.law.packed_info() if code & VIOLATED or due else None
            self.report_funnels(t, info if code & VIOLATED else None)
            self.publish_outputs(stamp, tau, not code & NONFINITE, info if due else None)
            return
        eta, nu, eta_d, eta_d_dot, eta_d_ddot = (np.array(r) for r in rows)
        reference = _reference_at(h, eta_d, eta_d_dot, eta_d_ddot)
        if estimate is not None:
            theta_hat = self.law.vehicle.earth_acceleration_from_body_force(
                eta, np.array(estimate.values))
        else:
            theta_hat = np.zeros(6)
        tau, info = self.law.step(t, eta, nu, reference, theta_hat)
        self.report_funnels(t, info)
        tau = np.asarray(tau, float)
        self.publish_outputs(stamp, tau, np.all(np.isfinite(tau)), info if due else None)

    def report_funnels(self, t, info):
        """Diagnostics of the PP-SMC's funnel violations and restarts (module docstring);
        ``info`` None: no violation this tick."""
        violation = None if info is None else info.get('violation')
        if violation is not None:
            violation = np.asarray(violation, bool).reshape(-1)[:6]
        if violation is not None and violation.any():
            gains = self.law.gains
            self.diag.increment('funnel_violations')
            restarts = np.asarray(info['restarts']).reshape(-1)[:6]
            self.diag.set_value('restarts', int(restarts.sum()))
            axes = ', '.join(AXES[i] for i in np.flatnonzero(violation))
            if gains.restart_on_violation:
                again = violation & (t - self.last_restart < np.asarray(gains.t_c))
                self.last_restart = np.where(violation, t, self.last_restart)
                level = Diagnostics.ERROR if again.any() else Diagnostics.WARN
                text = (f'funnel left on {axes} at t = {t:.2f} s: transient restarted '
                        f'({int(restarts.sum())} restarts'
                        + (', again within T_c' if again.any() else '') + ')')
            else:
                level = Diagnostics.ERROR
                text = (f'funnel left on {axes} at t = {t:.2f} s (restart_on_violation '
                        'false: the law runs outside its funnel)')
            self.set_fault('funnel', level, text)
            self.funnel_clear_at = t + float(np.max(gains.t_a))
        elif self.funnel_clear_at is not None and t >= self.funnel_clear_at:
            self.clear_fault('funnel')
            self.funnel_clear_at = None

    def publish_outputs(self, stamp, tau, finite, info):
        """Publish the wrench (zero and ERROR if not ``finite``) and, with the law's ``info``
        (None: not this tick), the sliding variables."""
        if finite:
            self.clear_fault('output')
        else:
            self.diag.increment('nonfinite_output')
            self.set_fault('output', Diagnostics.ERROR, 'the law gave a non-finite wrench: 0')
            tau = ZERO6
        self.diag.increment('ticks')
        self.commanding = not self.lockstep
        self.send('wrench_command', self.pub_command, vec6_bytes(tau, stamp))
        self.note_latency(stamp)
        if info is not None:
            label, values = sliding_vector(info)
            self.send('sliding', self.pub_sliding, array_bytes(values, label))
        if self.has_fault('dropped'):
            self.refresh_status()


#: The node class of this module (the container and the tooling make it by name).
NODE = ControllerNode


def main(args=None):
    return run(ControllerNode, args)


if __name__ == '__main__':
    sys.exit(main())
