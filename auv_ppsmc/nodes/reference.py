"""The ``reference`` node: eta_d(t), eta_d_dot(t), eta_d_ddot(t) for each measured state.

Subscribes: ``/auv/pose`` (only its stamp: t = stamp - origin).
Publishes: ``/auv/reference/pose``, ``/twist``, ``/accel`` stamped like the pose (map_ned; the
angular fields are Euler angles and their rates).
Parameters: ``reference.`` (the trajectory, live), ``rate_hz`` (to know the tick grid),
``time_origin`` (s of the stamps; < 0: the first pose), and the GraphNode ones.
Diagnostics: ``time_origin_ns``, ``latency_ms_*``; ERROR on a non-finite reference.
Modes: the same in lock-step and real time (event-driven, no timer). Details:
docs/node_graph.md.
"""

import math
import sys

from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor

from auv_ppsmc.core.reference import make_reference
from auv_ppsmc.ros.convert import EARTH_FRAME, eta_to_pose, pose_bytes, vec6_bytes
from auv_ppsmc.ros.node_util import Diagnostics, run
from auv_ppsmc.ros.graph_node import GraphNode
from auv_ppsmc.ros.topics import scenario_time

GROUPS = ['rate_hz', 'reference.']


class ReferenceNode(GraphNode):
    """Answers each pose with the reference at the pose's scenario time."""

    def __init__(self, **node_kwargs):
        super().__init__('reference', GROUPS, **node_kwargs)
        origin = self.declare_parameter('time_origin', -1.0, ParameterDescriptor(
            description='Scenario time origin (s of the stamps); < 0: the first state.',
            read_only=True)).value
        self.origin_ns = int(round(origin * 1e9)) if origin >= 0 else None
        self.reference = make_reference(self.settings)
        eta_to_pose(np.asarray(self.reference(0.0)[0], float), 0)      # warm-up (JIT)
        self.pub_pose = self.publisher('reference_pose', PoseStamped)
        self.pub_twist = self.publisher('reference_twist', TwistStamped)
        self.pub_accel = self.publisher('reference_accel', AccelStamped)
        self.subscribe('pose', PoseStamped, self.on_pose)
        self.start_barrier()

    def check_settings(self, settings):
        make_reference(settings)

    def on_settings(self, settings):
        self.reference = make_reference(settings)

    def on_pose(self, sample):
        stamp = sample.stamp_ns
        if self.origin_ns is None:
            self.origin_ns = stamp
            self.diag.set_value('time_origin_ns', stamp)
        t = scenario_time(stamp, self.origin_ns, self.dt)
        at = getattr(self.reference, 'at', None)          # one time in floats (Helix)
        if at is not None:
            eta_d, eta_d_dot, eta_d_ddot = at(t)
        else:
            eta_d, eta_d_dot, eta_d_ddot = (np.asarray(v, float).tolist()
                                            for v in self.reference(t))
        if not math.isfinite(sum(eta_d) + sum(eta_d_dot) + sum(eta_d_ddot)):
            self.diag.increment('nonfinite_output')
            self.set_fault('output', Diagnostics.ERROR, f'non-finite reference at t = {t}')
            return
        self.clear_fault('output')
        self.send('reference_pose', self.pub_pose, pose_bytes(eta_d, stamp, EARTH_FRAME))
        self.send('reference_twist', self.pub_twist, vec6_bytes(eta_d_dot, stamp, EARTH_FRAME))
        self.send('reference_accel', self.pub_accel, vec6_bytes(eta_d_ddot, stamp, EARTH_FRAME))
        self.note_latency(stamp)
        if self.has_fault('dropped'):
            self.refresh_status()


#: The node class of this module (the container and the tooling make it by name).
NODE = ReferenceNode


def main(args=None):
    return run(ReferenceNode, args)


if __name__ == '__main__':
    sys.exit(main())
