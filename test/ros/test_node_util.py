"""node_util: run() exit codes and shutdown, Diagnostics on /diagnostics, the Watchdog.

Isolation: each test has its own rclpy Context on its own ROS_DOMAIN_ID, and subprocesses join
that domain (``ros_context`` and ``ros_env`` of test/ros/conftest.py).
"""

import os
import signal
import subprocess
import sys
import textwrap
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
from rclpy.node import Node

from auv_ppsmc.ros.node_util import (create_executor, Diagnostics, EXIT_CONFIG_ERROR,
                                     retire_executor, Watchdog)

pytestmark = pytest.mark.timeout(60)


NODE_SCRIPT = textwrap.dedent('''
    import atexit
    import gc
    import os
    import sys
    import time
    import rclpy
    from rclpy.node import Node
    from auv_ppsmc.ros.node_util import run
    from auv_ppsmc.ros.params import ParameterBinding


    class Probe(Node):
        def __init__(self):
            super().__init__('node_util_probe')
            if os.environ.get('PROBE_SLOW_START'):
                print('constructing', flush=True)
                time.sleep(2.0)
            self.binding = ParameterBinding(self, ['rate_hz', 'ppsmc.'])
            self.create_timer(0.01, self.tick)
            self.ticks = 0

        def tick(self):
            self.ticks += 1
            if self.ticks == 3:
                print('ticking', self.binding.settings['rate_hz'], 'frozen',
                      gc.get_freeze_count(), flush=True)
            if self.ticks == 5 and os.environ.get('PROBE_SELF_STOP'):
                rclpy.shutdown(context=self.context)    # the context ends, no handler ran

        def destroy_node(self):
            if os.environ.get('PROBE_HANG_TEARDOWN'):
                time.sleep(60.0)                # stands in for a middleware deadlock
            if os.environ.get('PROBE_SLOW_TEARDOWN'):
                print('tearing down', flush=True)
                time.sleep(0.5)                 # a teardown that takes its time
            super().destroy_node()


    def slow_exit():
        print('exiting', flush=True)
        time.sleep(0.5)                         # the interpreter and middleware shutting down


    if __name__ == '__main__':
        if os.environ.get('PROBE_SLOW_EXIT'):
            atexit.register(slow_exit)
        sys.exit(run(Probe, teardown_timeout=float(os.environ.get('PROBE_TEARDOWN_S', 5))))
''')


@pytest.fixture
def context(ros_context):
    """The test's own initialised Context (test/ros/conftest.py)."""
    return ros_context[0]


@pytest.fixture
def probe(tmp_path, ros_env):
    """probe(*ros_args, executor=None) -> Popen of a small node using run()."""
    script = tmp_path / 'probe.py'
    script.write_text(NODE_SCRIPT, encoding='utf-8')
    procs = []

    def _start(*ros_args, executor=None, slow_start=False, hang_teardown=False, slow=None,
               self_stop=False):
        env = dict(ros_env)
        if self_stop:
            env['PROBE_SELF_STOP'] = '1'
        if slow:
            env[f'PROBE_SLOW_{slow.upper()}'] = '1'
        if hang_teardown:
            env.update(PROBE_HANG_TEARDOWN='1', PROBE_TEARDOWN_S='1.0')
        if executor:
            env['AUV_PPSMC_EXECUTOR'] = executor
        if slow_start:
            env['PROBE_SLOW_START'] = '1'
        args = [sys.executable, str(script)] + (['--ros-args', *ros_args] if ros_args else [])
        proc = subprocess.Popen(args, env=env, cwd=tmp_path, text=True, start_new_session=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        procs.append(proc)
        return proc

    yield _start
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize('kind, kept', [('events', 1), ('single', 0)])
def test_a_retired_events_executor_is_never_destroyed(context, kind, kept):
    """rclpy 7.1.6's EventsExecutor can abort in its destructor: run() keeps it alive."""
    executor = create_executor(context=context, kind=kind)
    executor.shutdown()
    before = sys.getrefcount(executor)
    retire_executor(executor)
    assert sys.getrefcount(executor) - before == kept


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_signal_while_exiting_after_the_context_ended_changes_nothing(probe, sig):
    """The spin can end on the context shutting down before the node's own handler saw a signal
    (rclpy's handler first); a signal while the process then exits still changes nothing."""
    proc = probe(slow='exit', self_stop=True)
    assert proc.stdout.readline().split()[0] == 'ticking', proc.stderr.read()
    assert proc.stdout.readline().strip() == 'exiting', proc.stderr.read()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err


@pytest.mark.parametrize('executor', ['events', 'single'])
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_run_spins_and_stops_cleanly_on_signals(probe, executor, sig):
    proc = probe('-p', 'rate_hz:=50', executor=executor)
    line = proc.stdout.readline()
    assert line.split()[:3] == ['ticking', '50.0', 'frozen'], proc.stderr.read()
    assert int(line.split()[3]) > 1000     # the start-up's objects left the collector's reach
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert 'Traceback' not in err


@pytest.mark.parametrize('first, then, during', [
    (signal.SIGINT, signal.SIGINT, 'teardown'),       # Ctrl-C, then ros2 launch's own SIGINT
    (signal.SIGINT, signal.SIGTERM, 'teardown'),      # then the launcher's SIGTERM
    (signal.SIGTERM, signal.SIGTERM, 'teardown'),     # systemd / docker, twice
    (signal.SIGINT, signal.SIGINT, 'exit'),
    (signal.SIGINT, signal.SIGTERM, 'exit'),
    (signal.SIGTERM, signal.SIGINT, 'exit'),
], ids=lambda v: getattr(v, 'name', v))
def test_a_second_signal_does_not_interrupt_the_stop(probe, first, then, during):
    """The first signal (to the node's process group, as a terminal sends it) starts the stop;
    a second one arriving during the teardown, or while the interpreter exits after run()
    returned (where Python's default actions used to end the node with -2 or -15), changes
    nothing: exit 0, no traceback."""
    proc = probe(slow=during)
    assert proc.stdout.readline().split()[0] == 'ticking', proc.stderr.read()
    os.killpg(proc.pid, first)
    marker = 'tearing down' if during == 'teardown' else 'exiting'
    assert proc.stdout.readline().strip() == marker, proc.stderr.read()
    proc.send_signal(then)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert 'Traceback' not in err and 'Exception ignored' not in err, err


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_run_stops_cleanly_on_a_signal_while_the_node_starts(probe, sig):
    proc = probe(slow_start=True)
    assert proc.stdout.readline().strip() == 'constructing', proc.stderr.read()
    started = time.monotonic()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert 'Traceback' not in err and 'error' not in err
    assert time.monotonic() - started < 15


def test_a_hung_teardown_is_bounded_and_says_where(probe):
    """A teardown that never ends (Fast DDS can deadlock in destroy_node) exits with 1 after
    the teardown timeout, with the stack of the hang on stderr."""
    proc = probe(hang_teardown=True)
    assert proc.stdout.readline().split()[0] == 'ticking', proc.stderr.read()
    proc.send_signal(signal.SIGINT)
    started = time.monotonic()
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 1, err
    assert time.monotonic() - started < 10
    assert 'Timeout (0:00:01)!' in err and 'destroy_node' in err, err


@pytest.mark.parametrize('ros_args, mentions', [
    (('-p', 'ppsmc.k2:=[0.1, 0.1]'), 'ppsmc.k2'),
    (('-p', 'rate_hz:=fast'), 'rate_hz'),
    (('--params-file', '/nonexistent/params.yaml'), 'params file'),
])
def test_run_turns_a_bad_configuration_into_exit_code_2(probe, ros_args, mentions):
    proc = probe(*ros_args)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == EXIT_CONFIG_ERROR
    errors = [line for line in err.splitlines() if 'error: ' in line and '[rcl]' not in line]
    assert len(errors) == 1, err
    assert errors[0].startswith('probe.py: error: ') and mentions in errors[0]
    assert 'Traceback' not in err


def test_run_refuses_an_unknown_executor(probe):
    proc = probe(executor='threads')
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == EXIT_CONFIG_ERROR
    assert 'AUV_PPSMC_EXECUTOR' in err


def test_diagnostics_published_and_rate_limited(context):
    node = Node('diag_probe', context=context)
    listener = Node('diag_listener', context=context)
    received = []
    listener.create_subscription(DiagnosticArray, '/diagnostics', received.append, 10)
    executor = create_executor(context)
    executor.add_node(node)
    executor.add_node(listener)
    try:
        diagnostics = Diagnostics(node, rate_hz=2.0, timer=False)
        deadline = time.monotonic() + 20
        while node.count_subscribers('/diagnostics') < 1 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        diagnostics.set_status(Diagnostics.WARN, 'pose input stale')
        diagnostics.increment('stale_pose')
        diagnostics.increment('stale_pose', 2)
        diagnostics.set_value('rate_hz', 100.0)
        assert diagnostics.publish()
        assert not diagnostics.publish()            # within the 0.5 s period
        while not received and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        status = received[0].status[0]
        assert status.level == DiagnosticStatus.WARN
        assert (status.name, status.hardware_id) == ('diag_probe', 'auv_ppsmc')
        assert status.message == 'pose input stale'
        assert {kv.key: kv.value for kv in status.values} == {'stale_pose': '3',
                                                              'rate_hz': '100.0'}
        diagnostics.set_status(3, 'no clock')       # int levels are accepted
        assert diagnostics.publish(force=True)
        while len(received) < 2 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert received[1].status[0].level == DiagnosticStatus.STALE
        diagnostics.destroy()
    finally:
        executor.shutdown()
        node.destroy_node()
        listener.destroy_node()


def test_diagnostics_timer_publishes_without_being_asked(context):
    node = Node('diag_timer', context=context)
    received = []
    node.create_subscription(DiagnosticArray, '/diagnostics', received.append, 10)
    executor = create_executor(context)
    executor.add_node(node)
    try:
        Diagnostics(node, rate_hz=20.0)
        deadline = time.monotonic() + 20
        while len(received) < 3 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert len(received) >= 3
        assert received[-1].status[0].message == 'starting'
    finally:
        executor.shutdown()
        node.destroy_node()


def test_diagnostics_refuses_a_bad_rate(context):
    node = Node('diag_bad_rate', context=context)
    try:
        with pytest.raises(ValueError, match='rate_hz'):
            Diagnostics(node, rate_hz=0.0)
    finally:
        node.destroy_node()


class _CountingTimer:
    """An rclpy Timer that counts its resets."""

    def __init__(self, timer, resets):
        self._timer, self._resets = timer, resets

    def reset(self):
        self._resets.append(time.monotonic())
        self._timer.reset()

    def __getattr__(self, name):
        return getattr(self._timer, name)


def test_watchdog_fires_only_unfed_then_every_period_until_fed(context):
    """Fed, it never fires (a 2 s timeout against 10 ms feeds: no stall breaks that) and a
    feed makes no timer reset; unfed, it fires once the timeout passed and then every period;
    fed again, it stops."""
    node = Node('watchdog_test', context=context)
    executor = create_executor(context)
    executor.add_node(node)
    fired = []
    try:
        dog = Watchdog(node, 2.0, 0.01, lambda: fired.append(time.monotonic()))
        timer, resets = dog._timer, []
        dog._timer = _CountingTimer(timer, resets)
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            dog.feed()
            fed = time.monotonic()               # at or after the feed's own clock reading
            executor.spin_once(timeout_sec=0.01)
        assert fired == [] and not dog.expired
        assert resets == []                      # a feed does not touch the timer
        dog._timer = timer
        guard = time.monotonic() + 30.0
        while len(fired) < 3 and time.monotonic() < guard:
            executor.spin_once(timeout_sec=0.01)
        assert len(fired) >= 3 and dog.expired
        assert fired[0] - fed >= 2.0 - 0.05       # not before the timeout from the last feed
        dog.feed()
        assert not dog.expired
        count = len(fired)
        end = time.monotonic() + 0.2
        while time.monotonic() < end:
            dog.feed()
            executor.spin_once(timeout_sec=0.01)
        assert len(fired) == count
    finally:
        executor.shutdown()
        node.destroy_node()
