"""The launcher: run the six-process graph (recorder + five nodes) for one scenario, recorded.

In: :class:`LaunchOptions` (the configuration files and overrides, real time or lock-step, the
bag folder, timeouts, respawn, composition, real-time priority). Out: a bag (with the run's
``config.yaml``), the run folder (``config.yaml``, ``graph.yaml``, ``log/<node>.log``) and a
:class:`LaunchResult` (exit status, ticks, wall times, final statuses, CPU per process).

:class:`Launcher` runs it in steps: ``start`` (a free domain, the children's environment, the
recorder first, then reference, observer, controller, allocator, plant_sim), ``wait_until_ready``
(plant_sim past its start barrier), ``run`` (until ``/auv/sim/done``, with progress),
``drain`` (the recorder has every per-tick message, the final statuses), ``stop`` (the children
one at a time, the recorder last); :func:`launch` is that sequence in one call (the CLI's, the
tests' and the benches'). ``launch/sim.launch.py`` starts the same nodes through ``ros2
launch`` on a Jazzy install. The sequence, the environment it gives the children and why the
stop goes one at a time: docs/node_graph.md.
"""

from dataclasses import dataclass, field
import os
from pathlib import Path
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

from auv_ppsmc.progress import Progress
from auv_ppsmc.config import dump_parameter_file, load_settings
from auv_ppsmc.ros import names, topics, transport

#: Order of start (recorder first, plant_sim last); stop is the reverse, recorder last.
START_ORDER = names.GRAPH
#: The name of the one process of a composed graph (``launch(compose=True)``).
CONTAINER = 'container'
EXIT_OK, EXIT_FAILED, EXIT_INTERRUPTED = 0, 1, 0
#: Seconds the launcher listens on a randomly drawn domain for other nodes.
DOMAIN_PROBE_S = 0.5
#: Environment variable ``LO-HI`` restricting the random domain ids (default 1-101), so that
#: several users, or test runs, on one machine can keep to their own ranges.
DOMAIN_RANGE_ENV = 'AUV_PPSMC_DOMAIN_RANGE'


def domain_range():
    """(lo, hi) of the domain ids to draw from: :data:`DOMAIN_RANGE_ENV` or (1, 101)."""
    text = os.environ.get(DOMAIN_RANGE_ENV, '').strip()
    if not text:
        return 1, 101
    try:
        lo, hi = (int(v) for v in text.split('-'))
    except ValueError:
        raise ValueError(f'{DOMAIN_RANGE_ENV}={text!r}: expected LO-HI, e.g. 1-101') from None
    if not 0 <= lo <= hi <= 232:
        raise ValueError(f'{DOMAIN_RANGE_ENV}={text!r}: need 0 <= LO <= HI <= 232')
    return lo, hi


@dataclass
class LaunchResult:
    """What a launch produced."""

    bag_path: str
    exit_status: int
    ticks: int = 0
    wall_time_s: float = 0.0          # the whole launch, start of the first child to exit
    run_wall_time_s: float = 0.0      # first tick to the end (plant_sim's run_wall_s)
    start_to_done_s: float = 0.0      # all children started to /auv/sim/done (incl. barrier)
    run_dir: str = ''
    domain_id: int = 0
    interrupted: bool = False
    reason: str = ''
    return_codes: dict = field(default_factory=dict)
    killed: list = field(default_factory=list)
    recorder_counts: dict = field(default_factory=dict)
    statuses: dict = field(default_factory=dict)
    cpu_s: dict = field(default_factory=dict)
    restarts: dict = field(default_factory=dict)      # node -> times it was respawned


def _yaml_scalar(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_yaml_scalar(v) for v in value) + ']'
    return "'" + str(value).replace("'", "''") + "'"


#: GraphNode parameters (not in the schema) that :func:`launch` may set for every node.
NODE_PARAMETERS = ('stale_timeout_periods', 'late_timeout_periods', 'analysis_period_ticks')
#: The control chain: the processes that get the real-time settings (``realtime_priority``,
#: ``cpu_latency_us``); the recorder and the reference stay on the normal scheduler.
CONTROL_CHAIN = names.CONTROL_CHAIN
#: SCHED_FIFO priority of the control chain in real time (ros2_control's default, 50).
REALTIME_PRIORITY = 50
#: CPU wake-up latency (us) the control chain asks in real time (0: idle CPUs poll; -1: none).
CPU_LATENCY_US = 0


def graph_parameters(bag_dir, lockstep, nodes=START_ORDER, node_parameters=None,
                     realtime_priority=0, cpu_latency_us=-1):
    """The ROS-only parameters of the graph, as ``{section: {name: value}}``;
    ``realtime_priority`` > 0 asks SCHED_FIFO for the :data:`CONTROL_CHAIN`,
    ``cpu_latency_us`` >= 0 the CPU wake-up latency (held by each node of the chain)."""
    extra = dict(node_parameters or {})
    unknown = sorted(set(extra) - set(NODE_PARAMETERS))
    if unknown:
        raise ValueError(f'unknown node parameters {unknown}: one of {NODE_PARAMETERS}')
    sections = {
        '/**': dict({'lockstep': lockstep, 'wait_for': ','.join(nodes)}, **extra),
        'recorder': {'bag_path': str(bag_dir),
                     'topics': topics.recorder_topics() + ['/rosout', '/parameter_events'],
                     'discover': True, 'discover_prefix': '/auv/'},
    }
    chain = names.chain_parameters(realtime_priority, cpu_latency_us)
    if chain:
        sections.update({name: dict(chain) for name in CONTROL_CHAIN})
    return sections


def write_graph_yaml(path, sections):
    lines = []
    for section, values in sections.items():
        lines += [f'{section}:', '  ros__parameters:']
        lines += [f'    {k}: {_yaml_scalar(v)}' for k, v in values.items()]
    Path(path).write_text('\n'.join(lines) + '\n', encoding='utf-8')


def child_environment(domain_id, log_dir, real_time=False):
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if real_time:                   # loopback UDP, no shared memory (auv_ppsmc.ros.transport)
        Path(log_dir).mkdir(parents=True, exist_ok=True)
        env.update(transport.realtime_environment(env, log_dir))
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    env['ROS_LOG_DIR'] = str(log_dir)
    env['PYTHONUNBUFFERED'] = '1'
    env.pop('ROS_LOCALHOST_ONLY', None)
    package_root = str(Path(__file__).resolve().parents[2])
    paths = [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p]
    if package_root not in paths:
        env['PYTHONPATH'] = os.pathsep.join([package_root] + paths)
    return env


def _die_with_parent():
    """preexec_fn: SIGINT this child when the launcher dies (Linux), own session."""
    os.setsid()
    try:
        import ctypes
        libc = ctypes.CDLL('libc.so.6', use_errno=True)
        libc.prctl(1, signal.SIGINT)        # PR_SET_PDEATHSIG
    except OSError:
        pass


def node_command(name, param_files, sim_time):
    """Command line of node ``name`` (or of the :data:`CONTAINER` of all six)."""
    module = 'auv_ppsmc.nodes.container' if name == CONTAINER else f'auv_ppsmc.nodes.{name}'
    cmd = [sys.executable, '-m', module, '--ros-args']
    for path in param_files:
        cmd += ['--params-file', str(path)]
    cmd += ['-p', f'use_sim_time:={"true" if sim_time else "false"}']
    return cmd if name == CONTAINER else cmd + ['-r', f'__node:={name}']


class _Monitor:
    """The launcher's own node: /auv/sim/done and the statuses on /diagnostics."""

    def __init__(self, domain_id):
        import rclpy
        from rclpy.context import Context
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import UInt64
        from rclpy.signals import SignalHandlerOptions
        from auv_ppsmc.ros.node_util import create_executor
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('auv_ppsmc_launcher', context=self.context)
        self.executor = create_executor(self.context)
        self.executor.add_node(self.node)
        self.done = None
        self.statuses = {}
        self.node.create_subscription(UInt64, topics.name('done'), self._on_done,
                                      topics.latched_qos())
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 100)

    def _on_done(self, msg):
        self.done = int(msg.data)

    def _on_diag(self, msg):
        for status in msg.status:
            self.statuses[status.name] = {
                'level': int.from_bytes(bytes(status.level), 'little'),
                'message': status.message,
                'values': {kv.key: kv.value for kv in status.values}}

    def others(self):
        """Names of the other nodes seen on the domain."""
        return [n for n in self.node.get_node_names() if n != self.node.get_name()]

    def spin(self, seconds=0.05):
        self.executor.spin_once(timeout_sec=seconds)

    def recorder_counts(self):
        values = self.statuses.get(names.RECORDER, {}).get('values', {})
        out = {}
        for k, v in values.items():
            if k.startswith('/'):
                try:
                    out[k] = int(v)
                except ValueError:
                    pass
        return out

    def close(self):
        import rclpy
        try:
            self.executor.shutdown()
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)


def _say(report, text):
    if report:
        print(f'launch: {text}', file=sys.stderr, flush=True)


class _Stop(Exception):
    pass


class _StopRequest(threading.Event):
    """Set by a signal or by :meth:`Launcher.request_stop`; ``reason`` says which."""

    reason = 'interrupted (signal)'


#: Nodes that may be respawned (the recorder owns the bag, plant_sim the vehicle and clock).
RESPAWNABLE = ('reference', 'observer', 'controller', 'allocator')


class _Respawner:
    """Restarts the nodes named in ``names`` when they exit, after ``delay`` s."""

    def __init__(self, names, delay, start, result, report):
        bad = [n for n in names if n not in RESPAWNABLE]
        if bad:
            raise ValueError(f'respawn: {", ".join(bad)} cannot be respawned (only '
                             f'{", ".join(RESPAWNABLE)})')
        self.names = tuple(names)
        self.delay = float(delay)
        self.start = start
        self.result = result
        self.report = report
        self.due = {}

    def handle(self, children, dead):
        """Take care of the dead children it may restart; returns the others."""
        others = {}
        for name, code in dead.items():
            if name not in self.names:
                others[name] = code
            elif name not in self.due:
                _say(self.report, f'{name} exited ({code}); restarting in {self.delay:g} s')
                children[name].log_file.close()
                self.due[name] = time.monotonic() + self.delay
        for name, when in list(self.due.items()):
            if time.monotonic() >= when:
                del self.due[name]
                children[name] = self.start(name)
                self.result.restarts[name] = self.result.restarts.get(name, 0) + 1
                _say(self.report, f'{name} restarted (pid {children[name].pid})')
        return others


@dataclass
class LaunchOptions:
    """How to run the graph (:class:`Launcher`); every field has the CLI's default.

    ``config_paths``/``overrides``: parameter files (later override earlier) and ``key=value``
    strings, as ``auv-ppsmc sim``; ``duration``: scenario length (s, overrides
    ``duration_s``); ``bag_dir``: the bag folder to create (default: under the run folder);
    ``domain_id``: ROS_DOMAIN_ID (default: random in :func:`domain_range`, one where no other
    node shows up within :data:`DOMAIN_PROBE_S`); ``real_time``: plant_sim on a wall-clock timer
    (else lock-step on simulated time); ``report``: one-line messages on stderr;
    ``progress``: a progress bar (a terminal) or lines while the scenario runs; ``timeout``:
    wall-clock limit of the run (default 60 s + 3 x duration in lock-step, 30 s + duration in
    real time); ``drain_timeout``, ``stop_timeout``, ``start_timeout``, ``settle`` (s to wait
    after the drain so the nodes' final 1 Hz statuses reach the bag); ``node_sim_time``: in
    lock-step every node on ``use_sim_time`` (False: only the recorder); ``respawn``: nodes of
    :data:`RESPAWNABLE` started again ``respawn_delay`` s after they exit; ``node_parameters``:
    values of :data:`NODE_PARAMETERS` for every node; ``compose``: the six nodes in one
    process (``auv_ppsmc.nodes.container``; not with ``respawn``); ``realtime_priority``: real
    time only, SCHED_FIFO priority of the :data:`CONTROL_CHAIN` (0 = off);
    ``cpu_latency_us``: real time only, the CPU wake-up latency the chain asks while it runs
    (-1 = no request; :class:`auv_ppsmc.ros.node_util.CpuLatencyRequest`).
    """

    config_paths: tuple = ()
    overrides: tuple = ()
    duration: float = None
    bag_dir: str = None
    domain_id: int = None
    real_time: bool = False
    report: bool = True
    progress: bool = False
    timeout: float = None
    drain_timeout: float = 10.0
    stop_timeout: float = 10.0
    start_timeout: float = 30.0
    run_dir: str = None
    settle: float = 1.2
    node_sim_time: bool = True
    respawn: tuple = ()
    respawn_delay: float = 1.0
    node_parameters: dict = None
    compose: bool = False
    realtime_priority: int = REALTIME_PRIORITY
    cpu_latency_us: int = CPU_LATENCY_US


class Launcher:
    """One run of the graph, in steps: :meth:`start`, :meth:`wait_until_ready`, :meth:`run`,
    :meth:`drain`, :meth:`stop` (:meth:`execute` runs them all and always stops;
    :meth:`request_stop` ends it early from another thread)."""

    def __init__(self, options):
        """Load and check the configuration (ConfigError before anything starts), write the
        run folder's ``config.yaml`` and ``graph.yaml``."""
        o = self.options = options
        self.wall0 = time.monotonic()
        if o.compose and o.respawn:
            raise ValueError('respawn needs one process per node: not with compose')
        settings = load_settings(list(o.config_paths), list(o.overrides))
        if o.duration is not None:
            settings = settings.replace(duration_s=float(o.duration))
        self.settings = settings
        self.lockstep = not o.real_time
        self.run_dir = Path(o.run_dir or tempfile.mkdtemp(prefix='auv_ppsmc_launch_'))
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.bag_dir = (Path(o.bag_dir) if o.bag_dir else self.run_dir / 'bag').resolve()
        self.config_yaml = self.run_dir / 'config.yaml'
        self.graph_yaml = self.run_dir / 'graph.yaml'
        dump_parameter_file(settings, self.config_yaml,
                            header='Complete configuration of this run (auv_ppsmc.ros.graph).')
        write_graph_yaml(self.graph_yaml, graph_parameters(
            self.bag_dir, self.lockstep, node_parameters=o.node_parameters,
            realtime_priority=0 if self.lockstep or o.compose else o.realtime_priority,
            cpu_latency_us=-1 if self.lockstep or o.compose else o.cpu_latency_us))
        self.log_dir = self.run_dir / 'log'
        self.log_dir.mkdir(exist_ok=True)
        d = settings['duration_s']
        self.timeout = o.timeout if o.timeout is not None else (
            60.0 + 3.0 * d if self.lockstep else 30.0 + d)
        self.result = LaunchResult(bag_path=str(self.bag_dir), exit_status=EXIT_FAILED,
                                   run_dir=str(self.run_dir))
        self.stop_event = _StopRequest()
        self.children = {}
        self.monitor = None
        self.env = None
        self.respawner = None
        self._previous_handlers = None

    def say(self, text):
        _say(self.options.report, text)

    def request_stop(self, reason):
        """Stop the run from another thread as Ctrl-C would (every child stopped, the bag
        closed; exit status 0, ``interrupted``), with ``reason`` as the result's reason."""
        self.stop_event.reason = str(reason)
        self.stop_event.set()

    def _start_child(self, name, append=True):
        sim_time = self.lockstep and (self.options.node_sim_time
                                      or name in (names.RECORDER, CONTAINER))
        return _start(name, [self.config_yaml, self.graph_yaml], sim_time, self.env,
                      self.log_dir, append)

    def _wait(self, condition, timeout, what, respawner=None, tick=None):
        _wait(condition, self.monitor, self.children, self.stop_event, timeout, what,
              respawner, tick)

    def start(self):
        """Signal handlers, the launcher's own node on a free domain, then the children: the
        recorder first (until its first status: its subscriptions exist), then the others."""
        o = self.options
        self._previous_handlers = _install_signal_handlers(self.stop_event)
        self.monitor, self.result.domain_id = _open_monitor(o.domain_id)
        self.env = child_environment(self.result.domain_id, self.log_dir, o.real_time)
        self.say(f'domain {self.result.domain_id}, '
                 f'{"lock-step" if self.lockstep else "real time"}, '
                 f'{self.settings["duration_s"]:g} s, bag {self.bag_dir}')
        self.respawner = _Respawner(o.respawn, o.respawn_delay, self._start_child, self.result,
                                    o.report)
        for name in [CONTAINER] if o.compose else START_ORDER:
            self.children[name] = self._start_child(name, append=False)
            if name in (CONTAINER, names.RECORDER):         # the recorder runs first
                self._wait(lambda: names.RECORDER in self.monitor.statuses, o.start_timeout,
                           f'the {name} to start')
        self.say('graph started; waiting for every node to be ready')

    def wait_until_ready(self):
        """Until plant_sim has passed the start barrier (every publisher matched, the
        recorder's included) and runs the scenario."""
        def running():
            values = self.monitor.statuses.get('plant_sim', {}).get('values', {})
            return self.monitor.done is not None or _int(values.get('ticks')) > 0
        self._wait(running, self.timeout, 'plant_sim to pass the start barrier',
                   self.respawner)
        self.say('running')

    def run(self):
        """Until ``/auv/sim/done`` (with progress: ticks, simulated time, rate, time left)."""
        run0 = time.monotonic()
        total = int(round(self.settings['duration_s'] * self.settings['rate_hz'])) + 1
        bar = Progress(total, 'launch', unit='tick', interval=5.0) if self.options.progress \
            else None

        def tick():
            if bar is not None:
                values = self.monitor.statuses.get('plant_sim', {}).get('values', {})
                bar.update(min(_int(values.get('ticks')), total))
        try:
            self._wait(lambda: self.monitor.done is not None, self.timeout,
                       'the end of the scenario (/auv/sim/done)', self.respawner, tick)
        finally:
            if bar is not None:
                if self.monitor.done is not None:
                    bar.update(self.monitor.done)
                bar.close()
        self.result.start_to_done_s = time.monotonic() - run0
        self.result.ticks = self.monitor.done
        self.say(f'scenario done: {self.result.ticks} ticks')

    def drain(self):
        """Until the recorder counts every per-tick message, then the final statuses."""
        o = self.options
        _drain(self.monitor, self.result.ticks, self.lockstep, o.drain_timeout,
               self.stop_event)
        _settle(self.monitor, o.settle, self.stop_event, names.GRAPH, o.drain_timeout)
        self.result.run_wall_time_s = _plant_run_wall(self.monitor, self.result.start_to_done_s)
        self.result.exit_status = EXIT_OK

    def stop(self):
        """Stop the children one at a time (the recorder last: it closes the bag), the
        launcher's node; copy the configuration into the bag; the exit status."""
        result = self.result
        if self.monitor is not None:
            result.statuses = dict(self.monitor.statuses)
            result.recorder_counts = self.monitor.recorder_counts()
        try:
            _stop_all(self.children, self.options.stop_timeout, result)
            if self.monitor is not None:
                self.monitor.close()
        finally:
            _restore_signal_handlers(self._previous_handlers)
            _clean_shared_memory()
        if self.bag_dir.is_dir():
            shutil.copy2(self.config_yaml, self.bag_dir / 'config.yaml')
        failed = {n: c for n, c in result.return_codes.items() if c not in (0, None)}
        if failed and result.exit_status == EXIT_OK:
            result.exit_status = EXIT_FAILED
            result.reason = f'children exited with {failed}'
        result.wall_time_s = time.monotonic() - self.wall0
        self.say(f'exit {result.exit_status}: {result.ticks} ticks, run '
                 f'{result.run_wall_time_s:.1f} s, launch {result.wall_time_s:.1f} s'
                 + (f' ({result.reason})' if result.reason else ''))
        return result

    def execute(self):
        """Every step; a signal (Ctrl-C, SIGTERM), a child that dies or a timeout stop the
        graph the same way. Returns the :class:`LaunchResult`: exit_status 0 when the scenario
        completed or the launcher was interrupted and stopped everything cleanly, 1 otherwise."""
        try:
            self.start()
            self.wait_until_ready()
            self.run()
            self.drain()
        except _Stop as why:
            self.result.reason = str(why)
            self.result.interrupted = self.stop_event.is_set()
            self.result.exit_status = (EXIT_INTERRUPTED if self.result.interrupted
                                       else EXIT_FAILED)
            self.say(f'stopping: {why}')
        finally:
            result = self.stop()
        return result


def launch(config_paths=(), overrides=(), **options):
    """Run the graph for one scenario and record it (:class:`Launcher` with
    :class:`LaunchOptions`); returns a :class:`LaunchResult`."""
    return Launcher(LaunchOptions(tuple(config_paths), tuple(overrides), **options)).execute()


def _int(text):
    try:
        return int(text)
    except (TypeError, ValueError):
        return 0


def _open_monitor(domain_id):
    """(monitor, domain id): the given domain, or a random one where no node is seen."""
    if domain_id is not None:
        return _Monitor(int(domain_id)), int(domain_id)
    for attempt in range(5):
        domain_id = random.randint(*domain_range())
        monitor = _Monitor(domain_id)
        end = time.monotonic() + DOMAIN_PROBE_S
        while time.monotonic() < end and not monitor.others():
            monitor.spin(0.05)
        if not monitor.others() or attempt == 4:
            return monitor, domain_id
        monitor.close()


def _start(name, param_files, sim_time, env, log_dir, append=False):
    out = open(log_dir / f'{name}.log', 'a' if append else 'w', encoding='utf-8')
    proc = subprocess.Popen(node_command(name, param_files, sim_time), env=env,
                            stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            preexec_fn=_die_with_parent)
    proc.log_file = out
    return proc


def _wait(condition, monitor, children, stop, timeout, what, respawner=None, tick=None):
    deadline = time.monotonic() + timeout
    while not condition():
        if tick is not None:
            tick()
        if stop.is_set():
            raise _Stop(getattr(stop, 'reason', 'interrupted (signal)'))
        dead = {n: p.returncode for n, p in children.items() if p.poll() is not None}
        if respawner is not None:
            dead = respawner.handle(children, dead)
        if dead:
            last = '; '.join(f'{n}: {_last_line(children[n])}' for n in dead)
            raise _Stop(f'{", ".join(dead)} exited early ({dead}) waiting for {what}: {last}')
        if time.monotonic() > deadline:
            raise _Stop(f'timeout after {timeout:g} s waiting for {what}')
        monitor.spin(0.05)


def _last_line(proc):
    """The last non-empty line of a child's log (its error message, usually)."""
    try:
        proc.log_file.flush()
        lines = Path(proc.log_file.name).read_text(errors='replace').strip().splitlines()
        return lines[-1] if lines else ''
    except OSError:
        return ''


def _drain(monitor, ticks, lockstep, timeout, stop):
    """Wait until the recorder counts ``ticks`` messages on every per-tick topic."""
    keys = topics.PER_TICK if lockstep else ('state', 'pose', 'twist')
    wanted = [topics.name(k) for k in keys if not (k == 'clock' and not lockstep)]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not stop.is_set():
        counts = monitor.recorder_counts()
        if all(counts.get(t, 0) >= ticks for t in wanted):
            return
        monitor.spin(0.1)


def cpu_seconds(pid):
    """User + system CPU time (s) of a running process, from /proc (None elsewhere)."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, ValueError, IndexError):
        return None


def _plant_run_wall(monitor, fallback):
    values = monitor.statuses.get('plant_sim', {}).get('values', {})
    try:
        return float(values['run_wall_s'])
    except (KeyError, ValueError):
        return fallback


def _settle(monitor, seconds, stop, names=(), timeout=0.0):
    """Spin until the monitor has a status of every node in ``names`` (at most ``timeout`` s:
    its discovery of a node can lag the run), then for ``seconds``: every node's final 1 Hz
    status reaches the bag and the result."""
    end = time.monotonic() + timeout
    while time.monotonic() < end and not stop.is_set() and not all(
            n in monitor.statuses for n in names):
        monitor.spin(0.05)
    end = time.monotonic() + seconds
    while time.monotonic() < end and not stop.is_set():
        monitor.spin(0.05)


def _stop_all(children, timeout, result):
    """Stop the nodes one by one (reverse start order), then the recorder, then the container:
    SIGINT, wait up to ``timeout`` s for the exit, else SIGKILL. Never two teardowns at once
    (see step 4 of the module's docstring)."""
    for name, proc in children.items():
        if proc.poll() is None:
            result.cpu_s[name] = cpu_seconds(proc.pid)
    nodes = [n for n in reversed(START_ORDER) if n in children and n != names.RECORDER]
    order = nodes + ([names.RECORDER] if names.RECORDER in children else []) + [
        n for n in children if n not in START_ORDER]                   # the container
    for name in order:
        proc = children[name]
        if interrupt(proc, timeout):
            result.killed.append(name)
        result.return_codes[name] = proc.returncode
        proc.log_file.close()


def interrupt(proc, timeout):
    """SIGINT the process ``proc`` (a ``subprocess.Popen``) if it runs and wait up to
    ``timeout`` s for its exit, else SIGKILL it; True if it had to be killed."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=timeout)
        return False
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return True


def _clean_shared_memory():
    tool = shutil.which('fastdds') or os.path.join(os.path.dirname(sys.executable), 'fastdds')
    if os.path.exists(tool):
        subprocess.run([tool, 'shm', 'clean'], stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, timeout=30, check=False)


def _install_signal_handlers(stop):
    if threading.current_thread() is not threading.main_thread():
        return None
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, lambda *_: stop.set())
    return previous


def _restore_signal_handlers(previous):
    for sig, handler in (previous or {}).items():
        signal.signal(sig, handler)
