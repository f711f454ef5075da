"""The ``observer`` node: the state estimator and the AFTSMDO (paper eqs. 21-26).

Subscribes: ``/auv/pose`` + ``/auv/twist`` (joined by stamp), ``/auv/wrench_achieved``.
Publishes: with ``estimator.enabled`` ``/auv/state_estimate/pose`` and ``/twist``; then
``/auv/disturbance_estimate`` (Theta_hat as a body force), ``/auv/observer/state`` (analysis).
Parameters: ``rate_hz observer. estimator. vehicle. stability.policy`` (the observer loop's
sampled-data check refuses or warns) and the GraphNode ones; a live change keeps the state.
Diagnostics: ``ticks``, ``resets``, ``bridged_gaps``, ``missed_wrenches``, ``latency_ms_*``.
Modes: lock-step: the state of tick k waits for the achieved wrench of tick k-1 (``simulate``
step for step); real time: the newest wrench within the grace time, a gap in the states
within it integrated in one-period steps, past it a reset. Details: docs/node_graph.md.
"""

from collections import deque
from functools import partial
import math
import struct
import sys

from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
import numpy as np
from std_msgs.msg import Float64MultiArray

from auv_ppsmc.config import AXES
from auv_ppsmc.core import frames, stability
from auv_ppsmc.core.estimator import StateEstimator
from auv_ppsmc.core.observer import Aftsmdo, ObserverGains, ObserverState
from auv_ppsmc.core.vehicle import Vehicle
from auv_ppsmc.ros.convert import (array_bytes, array_label, eta_floats_of, eta_to_pose,
                                   pose_bytes, pose_to_eta, vec6_bytes, vec6_to_twist)
from auv_ppsmc.ros.node_util import Diagnostics, run
from auv_ppsmc.ros.graph_node import GraphNode
from auv_ppsmc.ros.joins import StampJoin
from auv_ppsmc.ros.topics import DATA_DEPTH, tick_dt

GROUPS = ['rate_hz', 'observer.', 'estimator.', 'vehicle.', 'stability.policy']
STATE_LABEL = array_label('observer', [f'{f}.{a}' for f in ObserverState.labels() for a in AXES])

_PACK30 = struct.Struct('30d').pack_into      # Aftsmdo.step_measured's five rows
_PACK36 = struct.Struct('36d').pack_into      # its six (the estimator's eta_dot)


def observer_check(settings):
    """Refusal reason of the observer's sampled-data check under policy 'refuse', else None."""
    loop = stability.observer_loop(settings, 1.0 / settings['rate_hz'])
    if not loop.ok and settings['stability.policy'] == 'refuse':
        return (f'observer loop unstable at {settings["rate_hz"]:g} Hz: radius '
                f'{loop.spectral_radius:.3f} ({loop.detail})')
    return None


class ObserverNode(GraphNode):
    """AFTSMDO per measured state; publishes Theta_hat as a body wrench."""

    def __init__(self, **node_kwargs):
        super().__init__('observer', GROUPS, extra_check=observer_check, **node_kwargs)
        self.nominal = Vehicle.nominal(self.settings)
        self.observer = Aftsmdo(ObserverGains.from_settings(self.settings))
        self.estimator = StateEstimator.from_settings(self.settings, self.nominal)
        self.estimator_key = (self.settings.group('estimator'), self.settings['rate_hz'])
        self.k_est = None                # estimator tick (None: restart at the next state)
        self._warm_up()
        self.prev = None                 # (stamp, eta, nu) of the last state (estimated)
        self.prev_eta_dot = None         # its eta_dot
        self.measured = np.zeros((5, 6))  # real time: Aftsmdo.step_measured's input
        self.estimated = np.zeros((6, 6))  # the same with the estimator
        self.yaw = None
        self.join = StampJoin(('pose', 'twist'))
        self.waiting = deque()           # lock-step: states waiting for the wrench of k-1
        self.wrenches = {}               # stamp -> achieved wrench (lock-step, recent)
        self.latest_wrench = None        # (stamp, wrench)
        self.pub_state = self.publisher('observer_state', Float64MultiArray)
        self.pub_state_pose = self.publisher('state_pose', PoseStamped)
        self.pub_state_twist = self.publisher('state_twist', TwistStamped)
        self.pub_estimate = self.publisher('estimate', WrenchStamped)
        self.subscribe('pose', PoseStamped, partial(self.on_part, 'pose'))
        self.subscribe('twist', TwistStamped, partial(self.on_part, 'twist'))
        self.subscribe('wrench_achieved', WrenchStamped, self.on_wrench)
        self._check_stability(self.settings)
        self.start_barrier()

    def _warm_up(self):
        """Run each core function once on a throw-away observer (numba compiles it now,
        not on the first tick)."""
        z = np.zeros(6)
        spare = Aftsmdo(self.observer.gains)
        spare.reset(z)
        f0 = self.nominal.nominal_earth_acceleration(z, z, z)
        spare.step(self.dt, np.einsum('...ij,...j->...i', frames.jacobian(z), z), f0, f0)
        self.nominal.body_force_from_earth_acceleration(z, z)
        spare.step_measured(self.dt, np.zeros((5, 6)), self.nominal.model)
        pose_to_eta(eta_to_pose(z, 0), psi_hint=0.0)
        if self.estimator.enabled:
            est = StateEstimator(self.estimator.gains, self.nominal, self.dt)
            est.step(0, z, z)
            est.step(1, z, z, z)
            vec6_to_twist(z, 0)

    # --- parameters --------------------------------------------------------------------------

    def check_settings(self, settings):
        Vehicle.nominal(settings)
        Aftsmdo(ObserverGains.from_settings(settings))

    def on_settings(self, settings):
        self.nominal = Vehicle.nominal(settings)
        key = (settings.group('estimator'), settings['rate_hz'])
        if key != self.estimator_key:
            self.estimator = StateEstimator.from_settings(settings, self.nominal)
            self.estimator_key = key
            self.k_est = None
        else:
            self.estimator.vehicle = self.nominal
        new = Aftsmdo(ObserverGains.from_settings(settings))
        new.state, new._eta_dot = self.observer.state, self.observer._eta_dot
        self.observer = new
        self._check_stability(settings)

    def _check_stability(self, settings):
        loop = stability.observer_loop(settings, 1.0 / settings['rate_hz'])
        if loop.ok:
            self.clear_fault('stability')
        else:
            self.set_fault('stability', Diagnostics.WARN,
                           f'observer loop fails the sampled-data check ({loop.detail})')

    # --- inputs ------------------------------------------------------------------------------

    def on_wrench(self, sample):
        stamp = sample.stamp_ns
        tau = sample.values                      # six floats (no numpy before the kernel)
        self.latest_wrench = (stamp, tau)
        if self.lockstep:
            self.wrenches[stamp] = tau
            if len(self.wrenches) > DATA_DEPTH:
                del self.wrenches[min(self.wrenches)]
                self.diag.increment('discarded_wrenches')
            self._drain()

    def on_part(self, part, sample):
        for stamp, parts in self.join.add(part, sample.stamp_ns, sample):
            eta = eta_floats_of(parts['pose'], psi_hint=self.yaw)
            self.yaw = eta[5]
            state = (stamp, eta, parts['twist'].values)     # tuples of floats
            if self.lockstep:
                self.waiting.append(state)
                if len(self.waiting) > DATA_DEPTH:
                    self.waiting.popleft()
                    self.diag.increment('discarded_states')
                self._drain()
            else:
                self._process_real_time(state)

    def _drain(self):
        """Lock-step: process the waiting states whose previous wrench is in."""
        while self.waiting:
            state = self.waiting[0]
            if self.prev is None:
                tau = None
            elif self.prev[0] in self.wrenches:
                tau = self.wrenches[self.prev[0]]
            elif any(s > self.prev[0] for s in self.wrenches):
                tau = None                       # the wrench of t_{k-1} never comes: reset
                self.diag.increment('missed_wrenches')
            else:
                return
            self.waiting.popleft()
            self._process(state, tau)
            for old in [s for s in self.wrenches if s < state[0]]:
                del self.wrenches[old]

    def _process_real_time(self, state):
        tau = None
        gap = state[0] - self.prev[0] if self.prev is not None else 0
        if gap > self.stale_ns:
            self.prev = None                     # past the grace time: start again
            self.diag.increment('resets')
        elif gap > 1.5 * self.dt * 1e9:
            self.diag.increment('bridged_gaps')  # within the grace time: integrated
        if self.latest_wrench is None:
            self.set_fault('wrench', Diagnostics.WARN, 'no achieved wrench yet')
        elif state[0] - self.latest_wrench[0] > self.stale_ns:
            self.set_fault('wrench', Diagnostics.ERROR, 'achieved wrench stale: observer reset')
            self.diag.increment('resets')
        else:
            self.clear_fault('wrench')
            tau = self.latest_wrench[1]
        if tau is None:
            self.prev = None
        self._process(state, tau)

    # --- the observer ------------------------------------------------------------------------

    def _estimate(self, eta_m, nu_m, tau):
        """The estimator's (eta, nu, eta_dot) of this state as lists of floats (it restarts
        with the observer)."""
        restart = self.prev is None or tau is None or self.k_est is None
        self.k_est = 0 if restart else self.k_est + 1
        return self.estimator.step_one(self.k_est, eta_m, nu_m, None if restart else tau)

    def _process(self, state, tau):
        stamp, eta, nu = state
        eta_dot = None                         # without the estimator: J(eta) nu
        if self.estimator.enabled:            # floats: no numpy operation before the publish
            eta, nu, eta_dot = self._estimate(eta, nu, tau)
            self._publish_state(stamp, eta, nu)   # the controller's input: before the AFTSMDO
        dt = self._one_call(stamp, tau)
        if dt:                                 # real time, one period: one kernel call
            if eta_dot is None:                # rows MEASURED, no numpy operation
                x = self.measured
                _PACK30(x, 0, *self.prev[1], *self.prev[2], *eta, *nu, *tau)
            else:                              # rows ESTIMATED: the estimator's eta_dot
                x = self.estimated
                _PACK36(x, 0, *self.prev[1], *self.prev[2], *eta, *nu, *tau, *eta_dot)
            _, force, eta_dot, finite = self.observer.step_measured(dt, x, self.nominal.model)
            self.prev = (stamp, eta, nu)
            self.prev_eta_dot = eta_dot
            self._publish(stamp, force, finite, eta_dot)
            return
        if eta_dot is None:
            eta_dot = np.einsum('...ij,...j->...i', frames.jacobian(eta), nu)   # simulate()
        else:
            eta, nu, eta_dot = np.array(eta), np.array(nu), np.array(eta_dot)
        state = (stamp, eta, nu)
        if self.prev is None or tau is None:
            self.observer.reset(eta_dot)
            theta_hat = np.zeros(6)
        else:
            _, eta0, nu0 = self.prev
            dt = tick_dt(stamp, self.prev[0], self.dt)
            f0_start = self.nominal.nominal_earth_acceleration(eta0, nu0, tau)
            f0_end = self.nominal.nominal_earth_acceleration(eta, nu, tau)
            n = max(1, int(round(dt / self.dt)))
            if n == 1:
                theta_hat = self.observer.step(dt, eta_dot, f0_start, f0_end)
            else:                # real time, a late state: n steps along the straight line
                for j in range(1, n + 1):
                    a, b = (j - 1) / n, j / n
                    theta_hat = self.observer.step(
                        dt / n, self.prev_eta_dot + b * (eta_dot - self.prev_eta_dot),
                        f0_start + a * (f0_end - f0_start), f0_start + b * (f0_end - f0_start))
        self.prev = state
        self.prev_eta_dot = eta_dot
        force = self.nominal.body_force_from_earth_acceleration(eta, theta_hat)
        finite = np.all(np.isfinite(force)) and np.all(np.isfinite(
            self.observer.state.as_vector()))
        self._publish(stamp, force, finite, eta_dot)

    def _publish_state(self, stamp, eta, nu):
        """The estimator's state, lists of floats (a non-finite one is not published and
        restarts it)."""
        if math.isfinite(sum(eta) + sum(nu)):             # every element (no numpy operation)
            self.clear_fault('state_estimate')
            self.send('state_pose', self.pub_state_pose, pose_bytes(eta, stamp))
            self.send('state_twist', self.pub_state_twist, vec6_bytes(nu, stamp))
        else:
            self.diag.increment('nonfinite_output')
            self.set_fault('state_estimate', Diagnostics.ERROR,
                           'non-finite state estimate: reset')
            self.k_est = None

    def _one_call(self, stamp, tau):
        """The tick's length if this state takes :meth:`Aftsmdo.step_measured` (real time, a
        wrench and a state about one period back), else None; lock-step keeps ``simulate``'s
        own steps."""
        if self.lockstep or self.prev is None or tau is None:
            return None
        dt = tick_dt(stamp, self.prev[0], self.dt)
        return dt if round(dt / self.dt) <= 1 else None

    def _publish(self, stamp, force, finite, eta_dot):
        """Publish the estimate: a non-finite one resets the observer (at this state's
        ``eta_dot``) and publishes zero."""
        if not finite:
            self.diag.increment('nonfinite_output')
            self.set_fault('output', Diagnostics.ERROR, 'non-finite estimate: observer reset')
            self.observer.reset(eta_dot)
            force = np.zeros(6)
        else:
            self.clear_fault('output')
        self.diag.increment('ticks')
        self.send('estimate', self.pub_estimate, vec6_bytes(force, stamp))
        self.note_latency(stamp)
        if self.analysis_due('observer_state'):
            self.send('observer_state', self.pub_state,
                      array_bytes(self.observer.state.as_vector(), STATE_LABEL))
        if self.has_fault('dropped'):
            self.refresh_status()


#: The node class of this module (the container and the tooling make it by name).
NODE = ObserverNode


def main(args=None):
    return run(ObserverNode, args)


if __name__ == '__main__':
    sys.exit(main())
