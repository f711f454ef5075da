"""``ros2 launch auv_ppsmc sim.launch.py``: the six-process graph on a ROS 2 Jazzy install.

The same nodes, parameters and start barrier as ``auv-ppsmc launch`` (auv_ppsmc.ros.graph):
recorder, reference, observer, controller, allocator and plant_sim, each with
``parameters=[<config>, {use_sim_time, wait_for, ...}]`` (the recorder:
``{use_sim_time, bag_path, topics, discover_prefix}``).

Arguments (``name:=value``):

* ``config``: parameter file (default ``<share>/auv_ppsmc/config/default.yaml``);
* ``use_sim_time``: ``true`` (default) for the lock-step simulation, ``false`` for real time;
* ``bag``: the bag folder the recorder creates (default ``runs/sim``; must not exist);
* ``record``: ``true`` (default) starts the recorder and makes plant_sim wait for it;
* ``plant_sim``: ``true`` (default) starts the simulated vehicle; ``false`` leaves it out, for
  a real vehicle whose driver publishes ``/auv/pose`` and ``/auv/twist`` and applies
  ``/auv/thrusters/command`` (README, topic contract);
* ``driver``: a vehicle driver to start in plant_sim's place: ``bluerov2`` (this package's
  MAVLink driver ``bluerov2_driver``, real time: give ``use_sim_time:=false`` and a
  configuration with ``thrusters.model: t200``, e.g. ``config:=.../bluerov2_heavy.yaml``) or
  any ``package/executable``, started with the config file and ``use_sim_time``; needs
  ``plant_sim:=false``. Default '' (none: start the driver yourself);
* ``mavlink_url``: the bluerov2 driver's pymavlink connection (default
  ``udpin:0.0.0.0:14550``);
* ``realtime_priority``: real time only (``use_sim_time:=false``): the SCHED_FIFO priority
  (with locked memory) of plant_sim, observer, controller and allocator (default 50, ``0`` =
  the normal scheduler; a node the system refuses it WARNs once and runs on);
* ``cpu_latency_us``: real time only: the CPU wake-up latency (µs) those nodes ask while they
  run (``/dev/cpu_dma_latency``; default 0: idle CPUs poll rather than sleep, which costs
  power; ``-1`` = no request; refused: one WARN, the node runs on). Real time also
  gives every node UDP transports, no shared memory, unless ``FASTDDS_BUILTIN_TRANSPORTS`` or
  a Fast DDS profiles file is set: ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``, or with
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` a loopback-only UDP profile written to the
  temporary folder (auv_ppsmc.ros.transport, docs/realtime.md).

plant_sim publishes ``/auv/sim/done`` when the scenario ends and then idles; stop the launch
with Ctrl-C. Every node stops cleanly on any mix of the SIGINTs and SIGTERMs ros2 launch sends
(the terminal's, its own, its SIGTERM after ``sigterm_timeout``) and the recorder closes the bag.

:func:`node_list` computes the nodes from the arguments with plain Python (it needs no
``launch`` package, so the tests run it); :func:`generate_launch_description` hands its result
to ``launch_ros`` through an ``OpaqueFunction``.
"""

import os
import tempfile

from auv_ppsmc.ros.names import chain_parameters, CONTROL_CHAIN, GRAPH, NODES, RECORDER
from auv_ppsmc.ros.transport import realtime_environment

PACKAGE = 'auv_ppsmc'
#: The six executables, in start order (recorder first, plant_sim last): the one list.
EXECUTABLES = GRAPH
#: The nodes the start barrier names besides the recorder and plant_sim.
CORE_NODES = tuple(n for n in NODES if n != 'plant_sim')
#: (name, default, description) of each launch argument; config's default is found at launch.
ARGUMENTS = (
    ('config', None, 'Parameter file of the run.'),
    ('use_sim_time', 'true', 'true: lock-step simulation; false: real time.'),
    ('bag', 'runs/sim', 'Bag folder to create.'),
    ('record', 'true', 'Start the recorder.'),
    ('plant_sim', 'true', 'Start the simulated vehicle (false: a vehicle driver replaces it).'),
    ('driver', '', 'Vehicle driver to start: bluerov2, or package/executable (needs '
                   'plant_sim:=false).'),
    ('realtime_priority', '50', 'Real time: SCHED_FIFO priority of the control chain (0: off).'),
    ('cpu_latency_us', '0', 'Real time: CPU wake-up latency (us) the control chain asks '
     '(-1: no request).'),
    ('mavlink_url', 'udpin:0.0.0.0:14550', 'The bluerov2 driver\'s pymavlink connection.'),
)
#: This package's BlueROV2 driver (``driver:=bluerov2``) and its default MAVLink connection.
BLUEROV2_DRIVER = 'bluerov2_driver'
MAVLINK_URL = 'udpin:0.0.0.0:14550'


def _default_config():
    from ament_index_python.packages import get_package_share_directory
    return os.path.join(get_package_share_directory(PACKAGE), 'config', 'default.yaml')


def _recorder_topics():
    from auv_ppsmc.ros import topics
    return topics.recorder_topics() + ['/rosout', '/parameter_events']


def _flag(name, text):
    """A boolean launch argument, read as launch's IfCondition reads it."""
    value = str(text).strip().lower()
    if value in ('true', '1'):
        return True
    if value in ('false', '0'):
        return False
    raise ValueError(f'{name}:={text!r}: expected true or false')


def node_list(config, use_sim_time='true', bag='runs/sim', record='true', plant_sim='true',
              driver='', realtime_priority='50', mavlink_url=MAVLINK_URL, environ=None,
              cpu_latency_us='0'):
    """The nodes to start, from the launch arguments (strings, as ros2 launch passes them):
    a list of keyword arguments of ``launch_ros.actions.Node``, in start order."""
    sim_time, recording, with_plant = (_flag('use_sim_time', use_sim_time),
                                       _flag('record', record), _flag('plant_sim', plant_sim))
    driver = str(driver).strip()
    driver = '' if driver == 'none' else driver
    if driver and with_plant:
        raise ValueError(f'driver:={driver} takes plant_sim\'s place: add plant_sim:=false')
    # The start barrier names the nodes that are started: the recorder only when recording.
    wait_for = ','.join(([RECORDER] if recording else []) + list(CORE_NODES)
                        + (['plant_sim'] if with_plant else [])
                        + ([BLUEROV2_DRIVER] if driver == 'bluerov2' else []))
    try:
        priority = int(str(realtime_priority).strip())
    except ValueError:
        raise ValueError(f'realtime_priority:={realtime_priority!r}: an integer 0-99') from None
    if not 0 <= priority <= 99:
        raise ValueError(f'realtime_priority:={priority}: 0 (off) to 99')
    try:
        latency = int(str(cpu_latency_us).strip())
    except ValueError:
        raise ValueError(f'cpu_latency_us:={cpu_latency_us!r}: an integer >= -1') from None
    if latency < -1:
        raise ValueError(f'cpu_latency_us:={latency}: -1 (no request) or >= 0')
    chain = {} if sim_time else chain_parameters(priority, latency)   # real time only
    environ = os.environ if environ is None else environ
    env = {} if sim_time else realtime_environment(environ, tempfile.gettempdir())
    common = {'use_sim_time': sim_time, 'wait_for': wait_for}
    nodes = []
    for name in EXECUTABLES:
        if (name == 'recorder' and not recording) or (name == 'plant_sim' and not with_plant):
            continue
        parameters = [config, common]
        if name == 'recorder':
            parameters = [{'use_sim_time': sim_time, 'bag_path': bag,
                           'topics': _recorder_topics(), 'discover_prefix': '/auv/'}]
        elif name in CONTROL_CHAIN and chain:
            parameters = [config, dict(common, **chain)]
        nodes.append(_with_env({'package': PACKAGE, 'executable': name, 'name': name,
                                'output': 'screen', 'parameters': parameters}, env))
    if driver == 'bluerov2':
        params = dict(common, mavlink_url=mavlink_url, **chain)   # the driver's side of the chain
        nodes.append(_with_env({'package': PACKAGE, 'executable': BLUEROV2_DRIVER,
                                'name': BLUEROV2_DRIVER, 'output': 'screen',
                                'parameters': [config, params]}, env))
    elif driver:
        package, _, executable = driver.rpartition('/')
        nodes.append(_with_env({'package': package or PACKAGE, 'executable': executable,
                                'output': 'screen',
                                'parameters': [config, {'use_sim_time': sim_time}]}, env))
    return nodes


def _with_env(node, env):
    if env:
        node['additional_env'] = dict(env)
    return node


def generate_launch_description():
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    def nodes(context):
        values = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
        return [Node(**node) for node in node_list(**values)]

    actions = [DeclareLaunchArgument(name, default_value=_default_config() if default is None
                                     else default, description=description)
               for name, default, description in ARGUMENTS]
    return LaunchDescription(actions + [OpaqueFunction(function=nodes)])
