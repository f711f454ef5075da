"""Fault drills: how fast the graph reaches zero thrust when an input goes stale (real time).

The controller and the allocator run in-process on an isolated context with a probe node that
plays plant_sim, reference and observer at rate_hz (state, reference and estimate, each stamped
with the clock, the state last) and records the thrust arrays with their arrival times. After
``warm_s`` one input stops:

* ``state``: pose and twist stop (a dead driver or plant): the controller's watchdog sees no
  state for the grace time ``stale_timeout_periods``, sends its stop command, the allocator
  answers it with zero thrust;
* ``estimate``: the disturbance estimate stops (a dead observer): the controller finds it stale
  at the next state and stops the same way;
* ``reference``: the reference stops (a dead reference node): same;
* ``command``: the controller itself is gone (removed from the executor: a dead process): the
  allocator's watchdog finds the command stale and outputs zero thrust.

Measured: ``after_stale_periods`` = (first zero thrust - (last message of the stopped input +
stale timeout)) / dt, i.e. from the moment the input is stale by definition to zero thrust at
the thrusters' subscriber, and ``after_last_periods`` from the last message itself;
``thread_lag_periods``, the most the drill's own thread (which runs the nodes' callbacks too)
was behind its 100 Hz schedule until then: a starved process cannot react sooner than that;
``nonzero_after_zero``, thrust arrays after the first zero that are not zero (a backlog of late
commands acted on; the nodes' ``late_timeout_periods`` check skips those);
``zeros_before_stale``, zero thrust arrays between the last message and the moment the input
is stale (the allocator's watchdog bridging a stall of the commands; they resume, so these are
not the reaction); ``published_after_stale_periods``, the same as ``after_stale_periods`` but
at the moment the allocator published the first zero: what the nodes control, without the
delivery to the subscriber (seen once in 80 drills: 10 periods at the subscriber with the
thread on time, the ~100 ms of a reliable DDS repair holding the samples behind a lost one).

Used by test/ros/test_safety.py, test/ros/test_restart.py and the bench scripts.
"""

import time

from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, WrenchStamped
import numpy as np
import rclpy
from std_msgs.msg import Float64MultiArray

from auv_ppsmc.ros import topics
from auv_ppsmc.ros.convert import (array_from_msg, eta_to_pose, vec6_to_accel, vec6_to_twist,
                                   vec6_to_wrench)
from auv_ppsmc.ros.node_util import create_executor
from tooling.procs import pids_with, plant_started
from tooling.standin import StandIn

KINDS = ('state', 'estimate', 'reference', 'command')
_STOPPED = {'state': ('pose', 'twist'), 'estimate': ('estimate',),
            'reference': ('reference_pose', 'reference_twist', 'reference_accel'),
            'command': ()}
_TYPES = {'pose': PoseStamped, 'twist': TwistStamped, 'reference_pose': PoseStamped,
          'reference_twist': TwistStamped, 'reference_accel': AccelStamped,
          'estimate': WrenchStamped}
#: Publication order of one tick (the state last, as in the graph's real-time mode).
_ORDER = ('reference_pose', 'reference_twist', 'reference_accel', 'estimate', 'pose', 'twist')
ETA = np.array([2.0, 4.0, 1.0, 0.1, 0.2, 0.3])


def _messages(key, stamp):
    zero = np.zeros(6)
    if key == 'pose':
        return eta_to_pose(ETA, stamp)
    if key == 'twist':
        return vec6_to_twist(zero, stamp)
    if key == 'reference_pose':
        return eta_to_pose(np.zeros(6), stamp)
    if key == 'reference_twist':
        return vec6_to_twist(zero, stamp, 'map_ned')
    if key == 'reference_accel':
        return vec6_to_accel(zero, stamp)
    return vec6_to_wrench(zero, stamp)


def stale_to_zero_thrust(context, kind, warm_s=0.6, watch_s=None, warm_commands=30,
                         hang_guard_s=60.0):
    """Run one drill on ``context`` (see the module docstring); returns a dict of timings.
    The input stops after ``warm_s`` and at least ``warm_commands`` non-zero thrusts (a slow
    machine only takes longer to get there).
    ``watch_s``: how long to watch after the input stops (default: twice the grace time plus
    0.2 s, so that the allocator's own watchdog, fed by the controller's stop, fires too)."""
    from auv_ppsmc.nodes.allocator import AllocatorNode
    from auv_ppsmc.nodes.controller import ControllerNode
    if kind not in KINDS:
        raise ValueError(f'kind {kind!r}: one of {KINDS}')
    controller = ControllerNode(context=context)
    allocator = AllocatorNode(context=context)
    stand_in = StandIn(context, [controller, allocator], probe_name='drill_probe')
    executor = stand_in.executor
    dt = controller.dt
    if watch_s is None:
        watch_s = 2 * controller.stale_timeout_periods * dt + 0.2
    pubs = {k: stand_in.publisher(k, _TYPES[k]) for k in _ORDER}
    thrust, published = [], []                       # at the probe; by the allocator
    publish_thrust = allocator.publish_thrust

    def spy(tau, stamp_ns):
        published.append((time.monotonic(), bool(np.any(tau))))
        publish_thrust(tau, stamp_ns)
    allocator.publish_thrust = spy
    stand_in.listen('thrust', Float64MultiArray,
                    lambda m: thrust.append((time.monotonic(), array_from_msg(m))))
    try:
        if not stand_in.spin_until(stand_in.matched, 20.0):
            raise RuntimeError('drill: no match')
        stopped = _STOPPED[kind]
        start = time.monotonic()
        t_stop = None                  # the input stops once warm: warm_s and warm_commands
        last_sent, due, removed, moving_count = None, start, False, 0
        lags = []                              # (due, how late the probe's tick ran) after stop
        while t_stop is None or time.monotonic() < t_stop + watch_s:
            now = time.monotonic()
            if t_stop is None:
                moving_count = sum(1 for _, u in thrust if np.any(u))
                if now >= start + warm_s and moving_count >= warm_commands:
                    t_stop = now
                elif now > start + hang_guard_s:
                    raise RuntimeError(f'drill: {moving_count} commands in {hang_guard_s:g} s')
            if now >= due:
                if t_stop is not None and due >= t_stop:
                    lags.append((due, now - due))
                live = t_stop is None
                stamp = stand_in.probe.get_clock().now().nanoseconds
                for key in _ORDER:
                    if live or key not in stopped:
                        pubs[key].publish(_messages(key, stamp))
                        if key in stopped:
                            last_sent = time.monotonic()
                if kind == 'command' and not live and not removed:
                    executor.remove_node(controller)            # the controller dies
                    removed = True
                due += dt
            executor.spin_once(timeout_sec=max(0.0, min(due - time.monotonic(), dt)))
        if kind == 'command':      # the last command the allocator got (some were in flight)
            last_sent = max(t for t, u in thrust if np.any(u))
        stale = controller.stale_timeout_periods * dt
        # the reaction: a zero from the moment the input is stale on (the state that finds it
        # stale is stamped more than the stale timeout after the last message, which was stamped
        # before last_sent: 0.1 dt of margin); an earlier zero is the allocator's watchdog
        # bridging a stall in the commands, which resume after it (seen: at -0.36 periods)
        react = last_sent if kind == 'command' else last_sent + stale - 0.1 * dt
        zero = [t for t, u in thrust if t > react and not np.any(u)]
        early_zeros = sum(1 for t, u in thrust if last_sent < t <= react and not np.any(u))
        moving = [t for t, u in thrust if t < t_stop and np.any(u)]
        first_zero = min(zero) if zero else float('nan')
        # the command kind: from the last command the allocator answered, as it answered it
        sent_last = (max(t for t, moving in published if moving) if kind == 'command'
                     else last_sent)
        sent_react = sent_last if kind == 'command' else react
        sent_zero = min([t for t, moving in published if t > sent_react and not moving]
                        or [float('nan')])
        # the drill's own thread ran late by this much (a starved process: the nodes share it)
        lag = max([late for due, late in lags if due <= first_zero] or [0.0])
        return {
            'kind': kind, 'period_s': dt, 'stale_timeout_periods':
                controller.stale_timeout_periods,
            'commands_before': len(moving),
            'after_last_periods': (first_zero - last_sent) / dt,
            'after_stale_periods': (first_zero - last_sent - stale) / dt,
            'published_after_stale_periods': (sent_zero - sent_last - stale) / dt,
            'nonzero_after_zero': sum(1 for t, u in thrust if t > first_zero and np.any(u)),
            'thread_lag_periods': lag / dt,
            'zeros_before_stale': early_zeros,
            'controller_level': int(controller.diag.level[0]),
            'controller_message': controller.diag.message,
            'allocator_message': allocator.diag.message,
        }
    finally:
        stand_in.close()


# --- process faults in a running graph -------------------------------------------------------


def _sleep_until(when, thread):
    """Sleep until monotonic ``when``; False if the launch thread ended first."""
    while time.monotonic() < when:
        if not thread.is_alive():
            return False
        time.sleep(min(0.05, max(0.0, when - time.monotonic())))
    return thread.is_alive()


def _back_running(launcher, name, thread, timeout):
    """Monotonic time at which a new process of ``name`` sent its first status with ticks
    (the launcher's view of /diagnostics), None after ``timeout`` s or the end of the launch."""
    time.sleep(0.2)                     # the dead process's last statuses are in by now
    before = launcher.monitor.statuses.get(name)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and thread.is_alive():
        status = launcher.monitor.statuses.get(name)
        if status is not before and int(status['values'].get('ticks', 0) or 0) > 0:
            return time.monotonic()
        time.sleep(0.05)
    return None


def _pid_of(name, run_dir):
    """PID of the graph node ``name`` started for ``run_dir`` (its command names both)."""
    pids = pids_with(f'auv_ppsmc.nodes.{name} ', str(run_dir))
    return pids[0] if pids else None


def read_restart_bag(bag_dir):
    """(thrust [(log ns, u)], statuses [(log ns, name, level, message)]) of a recorded run."""
    from auv_ppsmc.ros.bag import BagReader
    thrust, statuses = [], []
    wanted = (topics.name('thrust'), '/diagnostics')
    for topic, type_name, data, log in BagReader(bag_dir).messages(list(wanted)):
        msg = BagReader.deserialize(type_name, data)
        if topic == topics.name('thrust'):
            thrust.append((log, array_from_msg(msg)))
        else:
            statuses += [(log, s.name, s.level[0], s.message) for s in msg.status]
    return thrust, statuses


def restart_drill(config, work_dir, domain_id, kills=('controller', 'observer'),
                  first_kill=8.0, hold=None, respawn_delay=1.0, max_duration=150.0):
    """A real-time graph run (:class:`graph.Launcher`, ``respawn=kills``) whose nodes in
    ``kills`` are SIGKILLed in turn and respawned by the launcher: the first ``first_kill`` s
    after plant_sim's start (after the first transient, so that the outage starts inside the
    funnels); each next one, and the end of the run (``Launcher.request_stop``), ``hold`` s
    (default: T_a + 2 s) after the previous node's new process reported running (its first
    status with ticks). So every node's segment after its return lasts at least ``hold``
    however slowly a loaded machine brings a process back (seen: 2-12 s).

    Returns ``(launch result, report)``; per killed node the report has, from the bag (true
    state, reference, thrust as logged by the recorder):

    * ``zero_thrust_after_s``: the first zero thrust after the kill (the grace time holds the
      last command first); ``nonzero_while_gone``: non-zero thrusts from then until the return;
    * ``commands_again_after_s``: the first non-zero thrust at least ``respawn_delay`` after the
      kill (no process can answer sooner: a zero thrust bridged by a command is not a return);
    * ``inside_sigma_after_return_s``: from that return until every axis is inside its final
      funnel width (``ppsmc.sigma_a``; angle errors taken modulo 2 pi) for good (until the
      next kill or the end), None if never; the restarted transient is designed to take at
      most T_a (``t_a_s``); ``segment_s``: that return to the segment's end;
    * the allocator's and controller's ERROR messages while it was gone, the peak position
      error of the outage and the error at the end of its segment.
    """
    import os
    from pathlib import Path
    import signal
    import threading
    from auv_ppsmc.analysis.bag_run import read_run, settings_for_bag
    from auv_ppsmc.config import load_settings
    from auv_ppsmc.core.frames import unwrap_to
    from auv_ppsmc.ros import graph
    work_dir = Path(work_dir)
    run_dir, bag_dir = work_dir / 'run', work_dir / 'bag'
    if hold is None:
        hold = float(np.max(load_settings([config])['ppsmc.t_a'])) + 2.0
    launcher = graph.Launcher(graph.LaunchOptions(
        (config,), duration=max_duration, bag_dir=bag_dir, run_dir=run_dir, real_time=True,
        respawn=tuple(kills), respawn_delay=respawn_delay, domain_id=domain_id, report=False))
    out = {}
    thread = threading.Thread(target=lambda: out.setdefault('result', launcher.execute()),
                              daemon=True)
    thread.start()
    deadline = time.monotonic() + 120
    while not plant_started(run_dir):
        if not thread.is_alive() or time.monotonic() > deadline:
            raise RuntimeError('restart drill: the graph did not start')
        time.sleep(0.05)
    next_at = time.monotonic() + first_kill
    killed = {}
    for name in kills:
        if not _sleep_until(next_at, thread):
            break
        pid = _pid_of(name, run_dir)
        if pid is None:
            raise RuntimeError(f'restart drill: no {name} process')
        os.kill(pid, signal.SIGKILL)
        killed[name] = time.time_ns()
        back = _back_running(launcher, name, thread, timeout=60.0)
        next_at = (back if back is not None else time.monotonic()) + hold
    if _sleep_until(next_at, thread):
        launcher.request_stop('restart drill: done')
    thread.join(max_duration + 120)
    if 'result' not in out:
        raise RuntimeError('restart drill: the launch did not end')
    result = out['result']
    settings = settings_for_bag(str(bag_dir))
    run = read_run(str(bag_dir), settings)
    t0 = int(run['stamps'][0])
    thrust, statuses = read_restart_bag(bag_dir)
    eta = run['eta'].copy()
    eta[:, 3:] = unwrap_to(eta[:, 3:], run['eta_d'][:, 3:])
    error = np.abs(eta - run['eta_d'])
    sigma = np.asarray(settings['ppsmc.sigma_a'], float)
    report = {}
    ends = list(killed.values())[1:] + [int(run['stamps'][-1])]
    for (name, kill), end in zip(killed.items(), ends):
        zero_from = next((log for log, u in thrust if log > kill and not np.any(u)), None)
        earliest = kill + int(respawn_delay * 1e9)
        resumed = next((log for log, u in thrust if log > earliest and np.any(u)), None)
        gone = [u for log, u in thrust
                if zero_from is not None and zero_from <= log < (resumed or end)]
        errors_gone = sorted({(n, m) for log, n, lev, m in statuses
                              if kill < log < (resumed or end) and lev == 2 and 'stale' in m})
        t = (run['stamps'] - t0) * 1e-9
        in_outage = (run['stamps'] >= kill) & (run['stamps'] <= end)
        in_segment = (run['stamps'] >= (resumed or end)) & (run['stamps'] <= end)
        inside = np.all(error <= sigma, axis=1)
        settle = None
        if resumed is not None and in_segment.any():
            seg = np.flatnonzero(in_segment)
            outside = seg[~inside[seg]]
            if not outside.size:
                settle = 0.0
            elif outside[-1] < seg[-1]:
                settle = float(t[outside[-1] + 1] - (resumed - t0) * 1e-9)
        report[name] = {
            'killed_at_s': round((kill - t0) * 1e-9, 3),
            'zero_thrust_after_s': None if zero_from is None else round((zero_from - kill) * 1e-9,
                                                                        4),
            'thrust_messages_while_gone': len(gone),
            'nonzero_while_gone': sum(1 for u in gone if np.any(u)),
            'commands_again_after_s': None if resumed is None else round((resumed - kill) * 1e-9,
                                                                         2),
            'inside_sigma_after_return_s': None if settle is None else round(settle, 2),
            'segment_s': None if resumed is None else round((end - resumed) * 1e-9, 2),
            't_a_s': float(np.max(settings['ppsmc.t_a'])),
            'errors_while_gone': [f'{n}: {m}' for n, m in errors_gone][:6],
            'peak_position_error_m': round(float(error[in_outage, :3].max()), 3),
            'position_error_at_segment_end_m': round(float(error[in_segment, :3][-1].max()), 4)
            if in_segment.any() else None}
    report['final_position_error_m'] = round(float(error[-100:, :3].max()), 4)
    report['restarts'] = dict(result.restarts)
    return result, report


def recorder_sigkill_drill(work_dir, domain_id, seconds=4.0, rate_hz=100.0):
    """Start the recorder as a process, publish a PoseStamped at ``rate_hz`` for ``seconds``,
    SIGKILL it, recover the bag: returns (sent, recovered on the topic, share kept)."""
    import os
    from pathlib import Path
    import signal
    import subprocess
    import sys
    from rclpy.context import Context
    from rosbags.rosbag2 import Reader
    from auv_ppsmc.ros.bag import recover
    work_dir = Path(work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    bag_dir = work_dir / 'sigkill_bag'
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    with open(work_dir / 'recorder.log', 'wb') as log:
        proc = subprocess.Popen([sys.executable, '-m', 'auv_ppsmc.nodes.recorder', '--ros-args',
                                 '-p', f'bag_path:={bag_dir}'], env=env, stdout=log,
                                stderr=subprocess.STDOUT)
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node('sigkill_talker', context=context)
    executor = create_executor(context)
    executor.add_node(node)
    pub = node.create_publisher(PoseStamped, topics.name('pose'), topics.data_qos())
    sent = 0
    try:
        end = time.monotonic() + 60
        while pub.get_subscription_count() < 1:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > end:
                raise RuntimeError('recorder drill: the recorder never subscribed')
        start = time.monotonic()
        while time.monotonic() < start + seconds:
            due = start + sent / rate_hz
            while time.monotonic() < due:
                executor.spin_once(timeout_sec=max(0.0, due - time.monotonic()))
            msg = eta_to_pose(ETA, node.get_clock().now().nanoseconds)
            msg.pose.position.x = float(sent)
            pub.publish(msg)
            sent += 1
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        from auv_ppsmc.ros.graph import _clean_shared_memory
        _clean_shared_memory()                 # the segments a SIGKILLed process leaves
    recover(bag_dir)
    with Reader(bag_dir) as reader:
        conns = [c for c in reader.connections if c.topic == topics.name('pose')]
        kept = sum(1 for _ in reader.messages(connections=conns))
    return sent, kept, kept / sent
