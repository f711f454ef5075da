"""What every node shares: the ``main()`` runner, ``/diagnostics``, real-time scheduling, the
watchdog.

Executor (measured with rclpy 7.1.6 on these machines, two nodes in one process, a 100 Hz
publisher and a subscriber, 8 s runs): ``SingleThreadedExecutor`` median latency 0.30-0.32 ms,
p99 0.6-1.0 ms, 0.09-0.10 core; ``rclpy.experimental.EventsExecutor`` driven by a ``spin_once``
loop 0.16-0.18 ms, p99 0.4-0.7 ms, 0.05 core. Across two processes (100 Hz ping, echo, 10 s):
round trip median 0.66 ms with SingleThreadedExecutor, 0.34-0.41 ms with the EventsExecutor
loop, pinger CPU 0.07 vs 0.03-0.04 core. Both shut down on SIGINT and SIGTERM within
0.15 s with a ``spin_once`` loop, and both ran sim-time timers and parameter services correctly.
``EventsExecutor.spin()`` itself runs no callbacks here, and ``MultiThreadedExecutor`` starves
timers, so neither is used. The default is the EventsExecutor loop; set
``AUV_PPSMC_EXECUTOR=single`` to use the SingleThreadedExecutor instead.
"""

from collections import namedtuple
from contextlib import contextmanager
import ctypes
import faulthandler
import gc
from functools import partial
import os
import signal
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.type_support import check_is_valid_msg_type

from auv_ppsmc.ros import wire

#: Environment variable choosing the executor of :func:`run`: 'events' (default) or 'single'.
EXECUTOR_ENV = 'AUV_PPSMC_EXECUTOR'
EXECUTORS = ('events', 'single')

#: Exit code of a node that cannot start because of its configuration.
EXIT_CONFIG_ERROR = 2

#: Seconds a node's teardown (destroy_node, rclpy shutdown) may take; see teardown_watchdog.
TEARDOWN_TIMEOUT_S = 5.0

# What spin_once can raise instead of ExternalShutdownException when a signal shuts the
# context down under it: RCLError "failed to initialize wait set / create timer: the given
# context is not valid" (SingleThreadedExecutor), InvalidHandle, and pybind11's RuntimeError
# "Unable to convert call argument '0' to Python object" (EventsExecutor). All are
# RuntimeErrors; they count as a shutdown only when the context is no longer ok.
SHUTDOWN_RACE = (RuntimeError,)


def publish_unless_shut_down(publisher, msg, context):
    """Publish ``msg``; False, nothing sent, when ``context`` is already shut down (a signal's
    race with a callback: rclpy raises "publisher's context is invalid", which the executor
    would log as FATAL). Any other failure is raised."""
    try:
        publisher.publish(msg)
    except SHUTDOWN_RACE:
        if context.ok():
            raise
        return False
    return True


def create_executor(context=None, kind=None):
    """A new executor for ``context``: ``kind`` 'events' or 'single' (default: from the env)."""
    kind = kind or os.environ.get(EXECUTOR_ENV) or 'events'
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == 'single':
        return SingleThreadedExecutor(context=context)
    raise ValueError(f'{EXECUTOR_ENV}={kind!r}: expected one of {EXECUTORS}')


def retire_executor(executor):
    """Keep a shut-down EventsExecutor from ever being destroyed (a SingleThreadedExecutor is
    left alone).

    Why: rclpy 7.1.6's EventsExecutor aborts the process in its destructor when its callback
    manager still holds a callback ("Destroying callback manager with callbacks remaining",
    ``::abort()``), even after a clean ``shutdown()``: measured, 18 of 293 controller processes
    stopped by SIGINT exited -6 instead of 0; 0 of 100 with this. Its nodes are destroyed after
    this and the process is about to exit, so the one object left costs nothing; call it only
    at the end (docs/recording.md).
    """
    if type(executor).__name__ == 'EventsExecutor':
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(executor))


def spin(executor, context=None, timeout_sec=0.1, stop=None):
    """Run callbacks until ``context`` (default: the global one) shuts down or ``stop()``.

    A ``spin_once`` loop: the only way the EventsExecutor runs callbacks here, and it ends
    within ``timeout_sec`` of a shutdown or of ``stop`` (a callable) returning True.
    """
    context = context or rclpy.get_default_context()
    while context.ok() and not (stop is not None and stop()):
        try:
            executor.spin_once(timeout_sec=timeout_sec)
        except SHUTDOWN_RACE:
            if context.ok():
                raise


def _program_name():
    return os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else 'auv_ppsmc'


class _StopOnSignals:
    """Python-level SIGINT/SIGTERM handlers of :func:`run`, installed before ``rclpy.init``.

    rclpy's own handlers (Jazzy) wake the executors, shut every context down and chain to
    these. The first signal starts the stop; every later one does nothing at all,
    so a launcher's second SIGINT or its SIGTERM cannot cut the clean-up short (closing the
    bag, destroying the nodes, rclpy shutdown). A handler here only sets
    :attr:`requested`, which ends the spin loop, because (measured, rclpy 7.1.6):

    * a KeyboardInterrupt raised inside a callback that the EventsExecutor runs from C++
      becomes "RuntimeError: Unable to convert call argument" (1-2 % of Ctrl-C's);
    * rclpy's SIGINT handler alone left the context running in about 1 % of Ctrl-C's.

    Until rclpy is initialised (:attr:`rclpy_started`) the first signal raises
    KeyboardInterrupt instead, to abort a slow start. The handler touches plain attributes
    only: anything taking a lock (``rclpy.ok()``, ``threading.Event``) can deadlock when the
    signal interrupts the main thread while it holds that lock.

    On leaving, SIGINT and SIGTERM stay ignored instead of getting their defaults back: the
    process is on its way out, and at exit Python resets its handlers to the default actions,
    so a second signal arriving while the interpreter and the middleware shut down killed the
    node (-2, -15; seen with a second SIGINT 20-200 ms after the first, docs/recording.md).
    That holds also when :attr:`requested` is still False: the spin can end on the context
    being shut down before this handler ran (on a loaded machine, SIGINT then SIGTERM ended
    three CI stops with -15 while the rule depended on :attr:`requested`). Handlers other
    than the defaults (an ignored SIGINT, a custom handler) are left alone.
    """

    DEFAULTS = ((signal.SIGINT, signal.default_int_handler), (signal.SIGTERM, signal.SIG_DFL))

    def __init__(self):
        self.requested = False
        self.rclpy_started = False
        self._previous = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for signum, default in self.DEFAULTS:
                if signal.getsignal(signum) is default:
                    self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc_info):
        for signum in self._previous:
            signal.signal(signum, signal.SIG_IGN)
        self._previous.clear()
        return False

    def _handle(self, signum, frame):
        first = not self.requested
        self.requested = True
        if first and not self.rclpy_started:
            raise KeyboardInterrupt


def run(node_factory, args=None, teardown_timeout=TEARDOWN_TIMEOUT_S, executor=None):
    """``main()`` of a node, after Jazzy's demo_nodes_py: init, create, spin, clean up.

    :param node_factory: called without arguments after ``rclpy.init``; returns the node (a
        node class works), or a list of nodes for one executor (composition). It reads
        ``--ros-args`` (``--params-file``, ``-p``) from the global context. A node with a
        ``close()`` method has it called after the executor stops, before it is destroyed.
    :param args: command-line arguments for ``rclpy.init`` (default ``sys.argv``).
    :param teardown_timeout: bound of the teardown after the spin (:func:`teardown_watchdog`).
    :param executor: 'events' or 'single' (default: :data:`EXECUTOR_ENV`, else 'events').
    :return: the process exit code: 0 after a normal shutdown (SIGINT, SIGTERM, any number
        and mix of them, context shutdown, also while starting); 2, with one line
        ``<program>: error: <reason>`` on stderr, when the node cannot start because of its
        configuration: rcl refusing the ``--ros-args`` (e.g. a missing ``--params-file``), or
        a ConfigError / other ValueError raised while the node is created; 1 when the
        teardown hangs (:func:`teardown_watchdog`).
    """
    with _StopOnSignals() as signals:
        return _run(node_factory, args, signals, teardown_timeout, executor)


def _run(node_factory, args, signals, teardown_timeout, executor_kind=None):
    nodes, executor = [], None
    try:
        try:
            rclpy.init(args=args)
            signals.rclpy_started = True
            executor = create_executor(kind=executor_kind)
            made = node_factory()
            nodes = list(made) if isinstance(made, (list, tuple)) else [made]
        except (ValueError, *SHUTDOWN_RACE) as exc:     # ConfigError is a ValueError
            return start_failed(exc, signals)
        for node in nodes:
            executor.add_node(node)
            node.get_logger().info('started')
        freeze_start_up_objects()
        spin(executor, stop=lambda: signals.requested)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        close_nodes(nodes)          # outside the bound: closing a bag is work, not a hang
        with teardown_watchdog(teardown_timeout):
            if executor is not None:
                executor.shutdown()
                retire_executor(executor)
            destroy_nodes(nodes)
            rclpy.try_shutdown()
    return 0


def freeze_start_up_objects():
    """Collect once, then move every object alive (the start-up's: modules, numba, rclpy,
    ~130 000 in a node) out of the garbage collector's reach (``gc.freeze``): a full
    collection then walks only what the loop made since, where it walked them all (34 ms
    measured in one node: 3 periods' stall at a random tick). docs/realtime.md."""
    gc.collect()
    gc.freeze()


@contextmanager
def teardown_watchdog(timeout=TEARDOWN_TIMEOUT_S):
    """Bound a node's teardown: if the block has not finished after ``timeout`` s (None or 0:
    no bound), every thread's Python stack goes to stderr and the process exits with code 1.

    Why: Fast DDS 2.14 (these wheels) can deadlock in ``rcl_node_fini`` when a remote endpoint
    is removed while the participant is destroyed (``DomainParticipant::set_listener`` spins,
    with the GIL held, on a listener callback blocked on a mutex; see
    :mod:`auv_ppsmc.ros.graph`). No Python thread can run then, so the bound is
    ``faulthandler.dump_traceback_later``, whose C thread needs no GIL. The recorder's bag is
    closed before its teardown, so nothing recorded is lost; the stack in the node's log says
    where it hung. Its exit code is 1, not 0: the teardown did not finish.
    """
    if not timeout or timeout <= 0:
        yield
        return
    faulthandler.dump_traceback_later(timeout, exit=True)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


def close_nodes(nodes):
    """Call ``close()`` of the nodes that have one (the recorder: its bag)."""
    for node in nodes:
        if callable(getattr(node, 'close', None)):
            node.close()


def destroy_nodes(nodes):
    """Destroy ``nodes``, closing those with a ``close()`` first (:func:`close_nodes`; a
    close must be idempotent)."""
    close_nodes(nodes)
    for node in nodes:
        node.destroy_node()


def start_failed(exc, signals):
    """The exit code for ``exc`` (a ValueError or a shutdown race) raised while starting:
    0 when a signal arrived meanwhile, else :data:`EXIT_CONFIG_ERROR` with one line on stderr
    for a configuration error (ValueError, rcl refusing the arguments); anything else is
    raised again. Call it from the ``except`` clause."""
    if signals.rclpy_started and (signals.requested or not rclpy.ok()):
        return 0                                        # a signal arrived while starting
    if not isinstance(exc, (ValueError, _rclpy.RCLError)):
        raise exc
    print(f'{_program_name()}: error: {exc}', file=sys.stderr)
    return EXIT_CONFIG_ERROR


RealtimeState = namedtuple('RealtimeState', 'priority memory_locked problem')
RealtimeState.__doc__ = ('What apply_realtime achieved: the SCHED_FIFO priority in force (0: '
                         'the normal scheduler), whether memory is locked, and why not (or None).')

_MCL_CURRENT, _MCL_FUTURE, _MCL_ONFAULT = 1, 2, 4


def _threads():
    try:
        return [int(t) for t in os.listdir('/proc/self/task')]
    except OSError:                                   # not Linux: the calling thread only
        return [0]


def apply_realtime(priority, lock_memory=True):
    """Real-time scheduling of this process, the way ros2_control's control loop asks for it:
    SCHED_FIFO at ``priority`` (1-99) for every thread (the middleware's threads included;
    threads made later inherit it) and, with ``lock_memory``, ``mlockall(MCL_CURRENT |
    MCL_FUTURE | MCL_ONFAULT)``: every page the process has touched, or touches later, stays in
    memory, so that no page fault stalls a tick once the loop has run (ONFAULT: pages are
    locked as they are used, not all mappings faulted in at once, which would make each
    node's resident memory the ~0.7 GB its libraries map). ``priority`` 0 does nothing.

    Nothing raises: when the system refuses (no CAP_SYS_NICE / rtprio limit, no CAP_IPC_LOCK /
    memlock limit), the returned :class:`RealtimeState` says so in ``problem`` (one line for a
    WARN) and the process runs on as it was.
    """
    if priority <= 0:
        return RealtimeState(0, False, None)
    problems, param, refused = [], os.sched_param(int(priority)), None
    for _ in range(2):                  # twice: a thread started meanwhile is caught the 2nd time
        for tid in _threads():
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, param)
            except ProcessLookupError:
                continue                                # the thread ended meanwhile
            except OSError as exc:
                refused = exc
    if refused is not None:
        problems.append(f'SCHED_FIFO priority {priority} refused ({refused.strerror}): running '
                        'with the normal scheduler (needs CAP_SYS_NICE or an rtprio limit, e.g. '
                        '"@realtime - rtprio 99" in /etc/security/limits.conf)')
    locked = False
    if lock_memory:
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            locked = libc.mlockall(_MCL_CURRENT | _MCL_FUTURE | _MCL_ONFAULT) == 0
            why = os.strerror(ctypes.get_errno()) if not locked else ''
        except (OSError, AttributeError) as exc:
            why = str(exc)
        if not locked:
            problems.append(f'mlockall refused ({why}): memory not locked (needs CAP_IPC_LOCK '
                            'or a memlock limit, e.g. "@realtime - memlock unlimited")')
    return RealtimeState(0 if refused is not None else int(priority), locked,
                         '; '.join(problems) or None)


#: The kernel's PM QoS interface for the CPUs' wake-up latency (``Documentation/power/pm_qos``).
CPU_LATENCY_DEVICE = '/dev/cpu_dma_latency'


class CpuLatencyRequest:
    """A request that no CPU of the machine takes more than ``us`` µs to wake from idle, held
    while this object is open (the kernel drops it when the file is closed, also when the
    process dies); 0: idle CPUs poll instead of halting, as cyclictest asks by default.

    Nothing raises: when the system refuses (the device is root's only, or absent), ``held``
    is False and ``problem`` says why in one line (for a WARN). ``us`` < 0 requests nothing.
    Why and what it costs (idle CPUs spin: power): docs/realtime.md.
    """

    def __init__(self, us, device=CPU_LATENCY_DEVICE):
        self.us, self.fd, self.problem = int(us), None, None
        if self.us < 0:
            return
        try:
            fd = os.open(device, os.O_WRONLY | os.O_CLOEXEC)
        except OSError as exc:
            self.problem = (f'CPU wake-up latency {self.us} us not requested ({device}: '
                            f'{exc.strerror}): idle CPUs may sleep deeply between ticks '
                            '(needs root or write access to the device)')
            return
        try:
            os.write(fd, self.us.to_bytes(4, sys.byteorder, signed=True))
        except OSError as exc:
            os.close(fd)
            self.problem = f'CPU wake-up latency {self.us} us refused ({exc.strerror})'
            return
        self.fd = fd

    @property
    def held(self):
        return self.fd is not None

    def close(self):
        """Drop the request (idempotent)."""
        fd, self.fd = self.fd, None
        if fd is not None:
            os.close(fd)


def _level_byte(level):
    """DiagnosticStatus levels are bytes in Jazzy; accept ints too."""
    return bytes([level]) if isinstance(level, int) else bytes(level)


class Diagnostics:
    """One ``diagnostic_msgs/DiagnosticStatus`` for a node, published on ``/diagnostics``.

    The node sets a level and message and counts events; the status is published at most at
    ``rate_hz`` (rate limited on the steady clock, so sim time running fast or paused does not
    change it) and stamped with the node's clock. With ``timer=True`` a steady-clock timer
    publishes it at that rate, which keeps ``/diagnostics`` alive when the node's inputs stop.
    """

    OK = DiagnosticStatus.OK
    WARN = DiagnosticStatus.WARN
    ERROR = DiagnosticStatus.ERROR
    STALE = DiagnosticStatus.STALE

    def __init__(self, node, rate_hz=1.0, hardware_id='auv_ppsmc', timer=True):
        if not rate_hz > 0:
            raise ValueError(f'diagnostics rate_hz = {rate_hz}: must be > 0')
        self._node = node
        self._hardware_id = hardware_id
        self._period_ns = int(1e9 / rate_hz)
        self._publisher = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._level = self.OK
        self._message = 'starting'
        self._values = {}
        #: The key-values themselves: a per-message path counts ``counts[k] = counts.get(k, 0)
        #: + 1`` without a call (:meth:`increment` is the same).
        self.counts = self._values
        self._last_publish_ns = None
        self._timer = None
        #: Called (no arguments) right before each publication, to refresh computed values.
        self.before_publish = None
        if timer:
            self._timer = node.create_timer(
                1.0 / rate_hz, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def level(self):
        """Current level (bytes, one of OK, WARN, ERROR, STALE)."""
        return self._level

    @property
    def message(self):
        """Current status message."""
        return self._message

    def set_status(self, level, message):
        """Set the level (OK, WARN, ERROR, STALE; int or bytes) and the one-line message."""
        self._level = _level_byte(level)
        self._message = str(message)

    def increment(self, key, n=1):
        """Add ``n`` to the counter ``key`` (created at 0)."""
        self._values[key] = self._values.get(key, 0) + n

    def set_value(self, key, value):
        """Set a key-value entry shown with the status."""
        self._values[key] = value

    def value(self, key, default=None):
        """The current value of ``key``."""
        return self._values.get(key, default)

    def status(self):
        """The DiagnosticStatus as it would be published now."""
        return DiagnosticStatus(
            level=self._level, name=self._node.get_name(), message=self._message,
            hardware_id=self._hardware_id,
            values=[KeyValue(key=str(k), value=str(v)) for k, v in self._values.items()])

    def publish(self, force=False):
        """Publish unless the last publication is less than one period old; True if published
        (False also once the context is shut down: a signal's race with a callback)."""
        now = time.monotonic_ns()
        due = self._last_publish_ns is None or now - self._last_publish_ns >= self._period_ns
        if not (due or force):
            return False
        if self.before_publish is not None:
            self.before_publish()
        level = self._level[0] if isinstance(self._level, bytes) else int(self._level)
        msg = wire.encode_diagnostics(   # CDR bytes: no message objects (~10x dearer)
            self._node.get_clock().now().nanoseconds, '', [(
                level, self._node.get_name(), self._message, self._hardware_id,
                list(self._values.items()))])
        if not publish_unless_shut_down(self._publisher, msg, self._node.context):
            return False
        self._last_publish_ns = now
        return True

    def destroy(self):
        """Release the timer and the publisher."""
        if self._timer is not None:
            self._node.destroy_timer(self._timer)
            self._timer = None
        self._node.destroy_publisher(self._publisher)


class PolledSubscription:
    """A raw subscription the executor never sees: its owner takes the waiting messages when
    it wants them (:meth:`take`, :meth:`waiting`), so a message's arrival wakes nobody.

    ``node``: the rclpy Node; ``msg_class``, ``topic``, ``qos``: as ``create_subscription``.
    Destroy it (:meth:`destroy`) before the node.
    """

    def __init__(self, node, msg_class, topic, qos):
        check_is_valid_msg_type(msg_class)          # imports the type support
        with node.handle:
            self.handle = _rclpy.Subscription(node.handle, msg_class, topic,
                                              qos.get_c_qos_profile())
        self.msg_class, self.qos_profile, self.topic_name = msg_class, qos, topic
        #: ``take()``: the oldest waiting message as (CDR bytes, message info), or None (the
        #: handle's own call: no Python frame per message).
        self.take = partial(self.handle.take_message, msg_class, True)

    def waiting(self):
        """Each waiting message, oldest first, as (CDR bytes, message info), until none is."""
        while (taken := self.take()) is not None:
            yield taken

    def get_publisher_count(self):
        return self.handle.get_publisher_count()

    def destroy(self):
        self.handle.destroy_when_not_in_use()


class Watchdog:
    """Calls ``on_expire()`` when not fed for ``timeout`` s, then every ``period`` s until fed.

    Feeding stores the time (no rcl call): the timer is armed for the deadline of the last
    feed and, when it fires fed since, re-armed for the new deadline, so a node whose inputs
    arrive on time wakes for its watchdog once per ``timeout`` (a timer reset per feed cost a
    wake-up of the EventsExecutor's timer thread per tick). Runs on the steady clock. Until
    the first :meth:`feed` it counts from its creation.
    """

    def __init__(self, node, timeout, period, on_expire):
        self._timeout_ns, self._period_ns = int(timeout * 1e9), int(period * 1e9)
        self._on_expire = on_expire
        self.expired = False
        self._node = node
        self._fed_ns = time.monotonic_ns()
        self._timer = node.create_timer(timeout, self._fire,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def feed(self):
        """The input arrived: the timeout counts from now."""
        self._fed_ns = time.monotonic_ns()
        if self.expired:
            self.expired = False
            self._arm(self._timeout_ns)

    def _arm(self, period_ns):
        self._timer.timer_period_ns = max(int(period_ns), 1)
        self._timer.reset()

    def _fire(self):
        if not self.expired:
            left = self._timeout_ns - (time.monotonic_ns() - self._fed_ns)
            if left > 0:                         # fed since it was armed: the new deadline
                self._arm(left)
                return
            self.expired = True
            self._arm(self._period_ns)
        self._on_expire()

    def destroy(self):
        self._node.destroy_timer(self._timer)
