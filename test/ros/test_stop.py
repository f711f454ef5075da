"""launch/sim.launch.py's graph, started and stopped the way ``ros2 launch`` and other
launchers do it, without the launch package (it is not on PyPI).

* The launch file's node list and arguments (:func:`node_list`) for its launch arguments, and
  :func:`generate_launch_description` with ``launch``/``launch_ros`` stubbed.
* Its six nodes started as launch_ros starts them (``<executable> --ros-args -r
  __node:=<name> --params-file <config> --params-file <the dict as a parameter file>``), all in
  one process group as a launcher's children are, then stopped with the signals of a real stop:
  lock-step, a terminal's Ctrl-C to the group, ``ros2 launch``'s own SIGINT to each node (it
  sends one when its stdin is not a terminal), then its SIGTERM (after ``sigterm_timeout``,
  5 s by default; here sooner); real time, SIGTERM to the group (systemd). Every node exits 0,
  the bag is complete and holds what was flushed before the signals.

What ros2 launch itself does beyond this (its event loop, ``output='screen'``, the temporary
parameter files it writes with ``yaml.dump``) is not exercised here; the README says what was
verified on a real Jazzy install and what was not.
"""

from contextlib import contextmanager
import importlib.util
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time
import types

import pytest
import yaml

from auv_ppsmc.config import dump_parameter_file, load_settings
from auv_ppsmc.ros import topics
from auv_ppsmc.ros.bag import BagReader
from auv_ppsmc.ros.node_util import TEARDOWN_TIMEOUT_S

REPO = Path(__file__).resolve().parents[2]
LAUNCH_FILE = REPO / 'launch' / 'sim.launch.py'
CONFIG = str(REPO / 'config' / 'default.yaml')
DURATION = 2.0
#: The watchdog's line when a node's teardown hit its bound (the Fast DDS teardown race).
BOUND_HIT = f'Timeout (0:00:0{TEARDOWN_TIMEOUT_S:.0f})!'


def sim_launch():
    spec = importlib.util.spec_from_file_location('sim_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# --------------------------------------------------------------------------- the launch file


def test_node_list_follows_the_launch_arguments():
    module = sim_launch()
    nodes = module.node_list('/c.yaml', bag='runs/x')
    assert [n['executable'] for n in nodes] == list(topics.ALL_NODES)
    everyone = ','.join(topics.ALL_NODES)
    for node in nodes:
        assert node['package'] == 'auv_ppsmc' and node['name'] == node['executable']
        if node['name'] == 'recorder':
            (params,) = node['parameters']
            assert params['bag_path'] == 'runs/x' and params['use_sim_time'] is True
            assert set(params['topics']) >= set(topics.recorder_topics())
        else:
            assert node['parameters'] == ['/c.yaml', {'use_sim_time': True,
                                                      'wait_for': everyone}]
    assert all('additional_env' not in node for node in nodes)        # lock-step: as it is
    nodes = module.node_list('/c.yaml', use_sim_time='False', record='false', environ={})
    assert [n['name'] for n in nodes] == list(topics.NODES)
    assert nodes[0]['parameters'][1] == {'use_sim_time': False,
                                         'wait_for': ','.join(topics.NODES)}
    # real time: SCHED_FIFO and the CPU wake-up latency for the control chain, UDP
    # transports for every node
    for node in nodes:
        chain = node['name'] in module.CONTROL_CHAIN
        assert node['parameters'][1].get('realtime.priority') == (50 if chain else None)
        assert node['parameters'][1].get('realtime.cpu_latency_us') == (0 if chain else None)
        assert node['additional_env'] == {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}
    nodes = module.node_list('/c.yaml', use_sim_time='false', realtime_priority='0',
                             cpu_latency_us='-1', environ={'FASTDDS_BUILTIN_TRANSPORTS': 'SHM'})
    assert all('realtime.priority' not in n['parameters'][-1] and 'additional_env' not in n
               and 'realtime.cpu_latency_us' not in n['parameters'][-1]
               for n in nodes)                              # off, and the user's transports
    nodes = module.node_list('/c.yaml', use_sim_time='false', cpu_latency_us='20', environ={})
    assert [n['parameters'][-1].get('realtime.cpu_latency_us') for n in nodes] == [
        20 if n['name'] in module.CONTROL_CHAIN else None for n in nodes]
    assert all('realtime.cpu_latency_us' not in n['parameters'][-1]
               for n in module.node_list('/c.yaml', cpu_latency_us='0'))   # lock-step: none
    with pytest.raises(ValueError, match='realtime_priority'):
        module.node_list('/c.yaml', use_sim_time='false', realtime_priority='100')
    for bad in ('-2', 'low'):
        with pytest.raises(ValueError, match='cpu_latency_us'):
            module.node_list('/c.yaml', use_sim_time='false', cpu_latency_us=bad)
    # A vehicle driver in plant_sim's place (the BlueROV2 driver, or any package's).
    nodes = module.node_list('/c.yaml', use_sim_time='false', plant_sim='false',
                             driver='my_vehicle/driver', realtime_priority='0')
    assert [n['executable'] for n in nodes] == list(topics.ALL_NODES[:-1]) + ['driver']
    assert nodes[-1]['package'] == 'my_vehicle'
    assert nodes[-1]['parameters'] == ['/c.yaml', {'use_sim_time': False}]
    assert 'plant_sim' not in nodes[1]['parameters'][1]['wait_for']
    # this package's BlueROV2 driver: in the start barrier, on the chain's priority
    nodes = module.node_list('/c.yaml', use_sim_time='false', plant_sim='false',
                             driver='bluerov2', mavlink_url='udpin:127.0.0.1:9', environ={})
    driver = nodes[-1]
    assert driver['executable'] == driver['name'] == 'bluerov2_driver'
    params = driver['parameters'][1]
    assert params['mavlink_url'] == 'udpin:127.0.0.1:9' and params['realtime.priority'] == 50
    assert params['realtime.cpu_latency_us'] == 0
    assert all(n['parameters'][-1].get('wait_for', 'bluerov2_driver').endswith(
        'bluerov2_driver') for n in nodes if n['name'] != 'recorder')
    assert module.node_list('/c.yaml', driver='none') == module.node_list('/c.yaml')
    with pytest.raises(ValueError, match='plant_sim:=false'):
        module.node_list('/c.yaml', driver='my_vehicle/driver')
    with pytest.raises(ValueError, match="record:='yes'"):
        module.node_list('/c.yaml', record='yes')


def test_launch_description_declares_the_arguments_and_starts_node_list(monkeypatch):
    """generate_launch_description, with launch/launch_ros stubbed: every argument declared
    with its default, and the OpaqueFunction makes one launch_ros Node per node_list entry
    from the arguments as given."""
    class Recorded:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context.launch_configurations[self.name]

    stubs = {
        'launch': {'LaunchDescription': Recorded},
        'launch.actions': {'DeclareLaunchArgument': Recorded, 'OpaqueFunction': Recorded},
        'launch.substitutions': {'LaunchConfiguration': LaunchConfiguration},
        'launch_ros': {},
        'launch_ros.actions': {'Node': Recorded},
        'ament_index_python.packages': {
            'get_package_share_directory': lambda name: f'/opt/share/{name}'},
    }
    for name, attrs in stubs.items():
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, module)
    module = sim_launch()
    (actions,) = module.generate_launch_description().args
    declared = {a.args[0]: a.kwargs['default_value'] for a in actions[:-1]}
    assert declared == {'config': '/opt/share/auv_ppsmc/config/default.yaml',
                        'use_sim_time': 'true', 'bag': 'runs/sim', 'record': 'true',
                        'plant_sim': 'true', 'driver': '', 'realtime_priority': '50',
                        'cpu_latency_us': '0', 'mavlink_url': 'udpin:0.0.0.0:14550'}
    given = dict(declared, bag='runs/b', plant_sim='false', driver='auv_ppsmc/my_driver')
    context = types.SimpleNamespace(launch_configurations=given)
    made = actions[-1].kwargs['function'](context)
    assert [node.kwargs for node in made] == module.node_list(**given)


# --------------------------------------------------------------------------- the graph


def command_line(node, param_dir):
    """The command launch_ros runs for ``node`` (a node_list entry): the console script,
    ``--ros-args``, the node name, and a ``--params-file`` per parameters entry (a dict goes
    to a file of its own, under ``/**``)."""
    script = Path(sys.executable).parent / node['executable']
    cmd = [str(script)] if script.exists() else [
        sys.executable, '-m', f'auv_ppsmc.nodes.{node["executable"]}']
    cmd += ['--ros-args', '-r', f'__node:={node["name"]}']
    for k, params in enumerate(node['parameters']):
        if isinstance(params, dict):
            path = param_dir / f'{node["name"]}_{k}.yaml'
            path.write_text(yaml.safe_dump({'/**': {'ros__parameters': params}}))
            params = path
        cmd += ['--params-file', str(params)]
    return cmd


@contextmanager
def running_graph(nodes, env, run_dir):
    """Start ``nodes`` in one new process group (the first is its leader), as a launcher's
    children are; yield ({name: Popen}, the group id); kill what is left at the end."""
    env = dict(env, ROS_LOG_DIR=str(run_dir / 'ros_log'))
    children, group = {}, None
    try:
        for node in nodes:
            log = open(run_dir / f'{node["name"]}.log', 'w', encoding='utf-8')
            children[node['name']] = subprocess.Popen(
                command_line(node, run_dir), env=env, cwd=run_dir, stdout=log,
                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                process_group=0 if group is None else group)
            log.close()
            group = group or children[node['name']].pid
        yield children, group
    finally:
        for proc in children.values():
            if proc.poll() is None:
                proc.kill()


def flushed(bag_dir):
    """{topic: messages} that metadata.yaml says are in the bag (as of the last flush)."""
    try:
        info = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())
        entries = info['rosbag2_bagfile_information']['topics_with_message_count']
    except (OSError, TypeError, KeyError, yaml.YAMLError):
        return {}
    return {e['topic_metadata']['name']: e['message_count'] for e in entries}


def wait_for(condition, children, timeout, what, state=lambda: ''):
    """Poll ``condition`` until it holds; fail if a child exits or ``timeout`` passes (the
    message names ``what`` and ends with ``state()``)."""
    deadline = time.monotonic() + timeout
    while not condition():
        dead = {n: p.returncode for n, p in children.items() if p.poll() is not None}
        assert not dead, f'{dead} exited while waiting for {what}'
        assert time.monotonic() < deadline, f'timeout waiting for {what} {state()}'
        time.sleep(0.1)


def signal_each(children, sig):
    for proc in children.values():
        if proc.poll() is None:
            proc.send_signal(sig)


def wait_all(children, timeout=30.0):
    """Exit codes; a child still running after ``timeout`` s is killed (a hang: None)."""
    codes, deadline = {}, time.monotonic() + timeout
    for name, proc in children.items():
        try:
            codes[name] = proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            codes[name] = None
    return codes


def assert_stopped_cleanly(codes, run_dir, bag_dir, before):
    """Every node exited 0 (the one exception the nodes allow: a teardown that hit its bound,
    exit 1 with its stack, as Fast DDS can deadlock a participant destroyed while another goes,
    which stopping the whole group at once invites: README, Safety and faults); the bag is
    closed (indexed, metadata.yaml final) and holds at least the ``before`` counts. Returns
    {topic: messages} of the bag."""
    logs = {n: (run_dir / f'{n}.log').read_text(errors='replace') for n in codes}
    for name, code in codes.items():
        if code == 1 and BOUND_HIT in logs[name]:
            print(f'{name}: teardown hit its {TEARDOWN_TIMEOUT_S:g} s bound (exit 1)')
            continue
        assert code == 0, (name, code, logs[name][-3000:])
        assert 'Traceback' not in logs[name], (name, logs[name][-3000:])
    reader = BagReader(bag_dir)
    assert reader.indexed
    counts = {name: info.message_count for name, info in reader.topics.items()}
    assert all(counts.get(t, 0) >= n for t, n in before.items()), (before, counts)
    assert flushed(bag_dir) == counts                              # the final metadata.yaml
    return counts


def short_config(tmp_path, duration):
    path = tmp_path / 'config.yaml'
    dump_parameter_file(load_settings([CONFIG]).replace(duration_s=duration), path)
    return str(path)


@pytest.mark.timeout(180)
def test_lockstep_graph_stops_cleanly_on_ctrl_c_under_ros2_launch(tmp_path, ros_env, capsys):
    """The issue's stop: the scenario done, then Ctrl-C to the process group, ros2 launch's
    own SIGINT to each node, then its SIGTERM. Every node exits 0; the bag is closed (index,
    metadata.yaml) with every tick of every per-tick topic; rosbags opens it; a copy cut short
    (power loss) makes ``auv-ppsmc report`` name the repair, which restores what was flushed
    before the signals."""
    from auv_ppsmc.cli import main as cli
    from rosbags.rosbag2 import Reader as RosbagsReader
    run_dir, bag_dir = tmp_path / 'run', tmp_path / 'lbag'
    run_dir.mkdir()
    config = short_config(tmp_path, DURATION)
    nodes = sim_launch().node_list(config, bag=str(bag_dir))
    ticks = int(round(DURATION * load_settings([config])['rate_hz'])) + 1
    per_tick = [topics.name(k) for k in topics.PER_TICK]
    with running_graph(nodes, ros_env, run_dir) as (children, group):
        wait_for(lambda: flushed(bag_dir).get(topics.name('done')) == 1, children, 120,
                 '/auv/sim/done in the bag')
        [(_, type_name, data, _)] = list(BagReader(bag_dir).messages([topics.name('done')]))
        assert BagReader.deserialize(type_name, data).data == ticks   # the open bag reads
        wait_for(lambda: all(flushed(bag_dir).get(t) == ticks for t in per_tick), children,
                 30, f'every tick ({ticks}) in the bag',
                 lambda: {t: flushed(bag_dir).get(t) for t in per_tick})
        before = flushed(bag_dir)
        os.killpg(group, signal.SIGINT)             # Ctrl-C in the terminal
        time.sleep(0.05)
        signal_each(children, signal.SIGINT)        # ros2 launch's own (non-interactive)
        time.sleep(1.0)
        signal_each(children, signal.SIGTERM)       # its escalation, sooner than 5 s
        codes = wait_all(children)
    counts = assert_stopped_cleanly(codes, run_dir, bag_dir, before)
    assert all(counts[t] == ticks for t in per_tick), counts
    with RosbagsReader(bag_dir) as bag:
        assert {c.topic: c.msgcount for c in bag.connections} == counts

    cut = shutil.copytree(bag_dir, tmp_path / 'cut')              # a power loss's bag
    mcap = cut / 'lbag_0.mcap'
    os.truncate(mcap, mcap.stat().st_size - 100)
    capsys.readouterr()
    assert cli(['report', str(cut), '--out', str(tmp_path / 'report')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and f'auv-ppsmc recover {cut}' in err and '--recover' in err
    assert cli(['recover', str(cut)]) == 0
    assert BagReader(cut).indexed and BagReader(cut).message_count >= sum(before.values())


@pytest.mark.timeout(180)
def test_real_time_graph_stops_cleanly_on_sigterm_to_the_group(tmp_path, ros_env):
    """Real time, mid-run: SIGTERM to every process (systemd stopping the unit). Every node
    exits 0; the bag is closed and holds at least what metadata.yaml counted before."""
    run_dir, bag_dir = tmp_path / 'run', tmp_path / 'rbag'
    run_dir.mkdir()
    nodes = sim_launch().node_list(short_config(tmp_path, 60.0), use_sim_time='false',
                                   bag=str(bag_dir))
    pose = topics.name('pose')
    with running_graph(nodes, ros_env, run_dir) as (children, group):
        wait_for(lambda: flushed(bag_dir).get(pose, 0) >= 150, children, 120,
                 '1.5 s of control in the bag')
        before = flushed(bag_dir)
        os.killpg(group, signal.SIGTERM)
        codes = wait_all(children)
    counts = assert_stopped_cleanly(codes, run_dir, bag_dir, before)
    assert counts[pose] >= 150
