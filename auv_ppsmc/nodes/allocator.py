"""The ``allocator`` node: body wrench -> 8 thruster forces (paper eq. 67, limits, failures).

Subscribes: ``/auv/wrench_command``.
Publishes: ``/auv/thrusters/command`` (u), with a T200 model ``/auv/thrusters/pwm``, then
``/auv/wrench_achieved`` (B u, stamped like the command), ``/auv/thrusters/saturation``
(analysis).
Parameters: ``rate_hz thrusters. faults.`` (``thrusters.failed`` live: re-solved without
them) and the GraphNode ones.
Diagnostics: ``commands``, ``zero_thrust``, ``stale_events``, ``late_commands``, ``failed``,
``rank``, ``saturation``, ``latency_ms_*``.
Modes: lock-step: one answer per command; real time: within the grace time without a command
the last thrust holds, past it a watchdog publishes zero thrust every period (ERROR).
Details: docs/node_graph.md.
"""

import math
import sys

from geometry_msgs.msg import WrenchStamped
import numpy as np
from std_msgs.msg import Float64, Float64MultiArray, UInt16MultiArray

from auv_ppsmc.core.allocation import Allocator, ThrusterFault
from auv_ppsmc.core.thrusters import ThrusterBank
from auv_ppsmc.core.vehicle import ZERO6
from auv_ppsmc.ros.convert import array_bytes, array_label, pwm_msg, vec6_bytes
from auv_ppsmc.ros.wire import encode_float64
from auv_ppsmc.ros.node_util import Diagnostics, run, Watchdog
from auv_ppsmc.ros.graph_node import GraphNode
from auv_ppsmc.ros.topics import scenario_time

GROUPS = ['rate_hz', 'thrusters.', 'faults.']


def _geometry(settings):
    """Every thrusters.* setting but 'failed' (a change of these rebuilds the allocator)."""
    return {k: v for k, v in settings.group('thrusters').items() if k != 'failed'}


class AllocatorNode(GraphNode):
    """Allocates each wrench command; zero thrust when the commands stop (real time)."""

    def __init__(self, **node_kwargs):
        super().__init__('allocator', GROUPS, **node_kwargs)
        self.allocator = Allocator.from_settings(self.settings)
        self.allocator.allocate_one(ZERO6)                         # warm-up (JIT)
        self.geometry = _geometry(self.settings)
        self.fault = ThrusterFault.from_settings(self.settings)
        self.origin_ns = None            # stamp of the first command: scenario time 0
        self.last_out_ns = -1            # stamp of the last achieved wrench published
        self.label = array_label('thrusters', self.settings['thrusters.names'])
        self.commanded = False
        self.watchdog = None
        self.pub_saturation = self.publisher('saturation', Float64)
        self.pub_thrust = self.publisher('thrust', Float64MultiArray)
        self.pub_achieved = self.publisher('wrench_achieved', WrenchStamped)
        self.pub_pwm = None
        self._set_thrusters(self.settings)
        self.subscribe('wrench_command', WrenchStamped, self.on_command)
        self._report_failed()
        self.start_barrier()

    def on_started(self):
        if not self.lockstep:
            self.watchdog = Watchdog(self, self.stale_ns * 1e-9, self.dt, self.command_stale)

    def check_settings(self, settings):
        Allocator.from_settings(settings)

    def _set_thrusters(self, settings):
        """Pulse widths only for T200 thrusters: the publisher is made when first needed."""
        bank = ThrusterBank.from_settings(settings)
        self.bank = bank if bank.has_pwm else None
        if self.bank is not None and self.pub_pwm is None:
            self.pub_pwm = self.publisher('pwm', UInt16MultiArray)
        self.pwm_label = array_label('pwm', settings['thrusters.names'])

    def on_settings(self, settings):
        others = _geometry(settings)
        if others == self.geometry:
            self.allocator.set_failed(settings['thrusters.failed'])
        else:
            self.allocator = Allocator.from_settings(settings)
        self.label = array_label('thrusters', settings['thrusters.names'])
        self._set_thrusters(settings)
        self.geometry = others
        self.fault = ThrusterFault.from_settings(settings)
        self._report_failed()

    def _apply_fault(self, stamp_ns):
        """Leave out the scheduled fault's thruster once it is detected (scenario time)."""
        if self.origin_ns is None:
            self.origin_ns = stamp_ns
        if self.fault is None:
            return
        t = scenario_time(stamp_ns, self.origin_ns, self.dt)
        known = self.fault.allocator_failed(self.settings['thrusters.failed'], t)
        if not np.array_equal(known, self.allocator.failed):
            self.allocator.set_failed(known)
            self.diag.increment('fault_reallocations')
            self.get_logger().warn(f'thruster {self.settings["thrusters.names"][self.fault.index]}'
                                   f' failed (t = {t:.3f} s): allocation re-solved without it')
            self._report_failed()

    def _report_failed(self):
        names = [n for n, f in zip(self.settings['thrusters.names'], self.allocator.failed) if f]
        self.diag.set_value('failed', ','.join(names))
        self.diag.set_value('rank', self.allocator.rank)
        if not names:
            self.clear_fault('thrusters')
        elif self.allocator.rank < 6:
            self.set_fault('thrusters', Diagnostics.ERROR,
                           f'failed thrusters {", ".join(names)}: rank {self.allocator.rank}, '
                           'not every wrench can be produced')
        else:
            self.set_fault('thrusters', Diagnostics.WARN,
                           f'failed thrusters {", ".join(names)}: allocation without them')

    def on_command(self, sample):
        stamp = sample.stamp_ns
        tau = sample.values
        # real time: a command that waited too long is skipped (a stop never)
        if any(tau) and self.skip_if_late('wrench command', stamp, 'late_commands'):
            return
        self.clear_fault('late')
        self.commanded = True
        if self.watchdog is not None:
            self.watchdog.feed()
        self.clear_fault('stale')
        self.diag.increment('commands')
        self._apply_fault(stamp)
        self.publish_thrust(tau, stamp)
        self.note_latency(stamp)

    def command_stale(self):
        """Real time watchdog (no command for the grace time, then every period): zero thrust."""
        if not self.commanded:
            self.set_fault('stale', Diagnostics.WARN, 'no wrench command yet: zero thrust')
        else:
            if not self.has_fault('stale'):
                self.diag.increment('stale_events')
            self.set_fault('stale', Diagnostics.ERROR, 'wrench command stale: zero thrust')
        self.diag.increment('zero_thrust')
        self.publish_thrust(ZERO6, self.now_ns())

    def publish_thrust(self, tau, stamp_ns):
        stamp_ns = max(int(stamp_ns), self.last_out_ns + 1)          # never back in time
        self.last_out_ns = stamp_ns
        u, achieved, ratio = self.allocator.allocate_one(tau)
        if not math.isfinite(sum(u) + sum(achieved)):                # every element finite
            self.diag.increment('nonfinite_output')
            self.set_fault('output', Diagnostics.ERROR, 'non-finite allocation: zero thrust')
            u, achieved, ratio = self.allocator.allocate_one(ZERO6)
        self.diag.set_value('saturation', ratio)
        self.send('thrust', self.pub_thrust, array_bytes(u, self.label))
        if self.bank is not None:
            widths = self.bank.pulse_widths(np.asarray(u))
            self.send('pwm', self.pub_pwm, pwm_msg(widths, self.pwm_label))
        self.send('wrench_achieved', self.pub_achieved, vec6_bytes(achieved, stamp_ns))
        if self.analysis_due('saturation'):
            self.send('saturation', self.pub_saturation, encode_float64(ratio))
        if self.has_fault('dropped'):
            self.refresh_status()


#: The node class of this module (the container and the tooling make it by name).
NODE = AllocatorNode


def main(args=None):
    return run(AllocatorNode, args)


if __name__ == '__main__':
    sys.exit(main())
