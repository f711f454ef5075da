"""The node graph's names, in one place and without imports (setup.py and the launch file read it).

* ``GRAPH``: the six processes of the graph, in the order the launcher starts them (the recorder
  first, plant_sim last; the stop is the reverse, the recorder last);
* ``DRIVERS``: vehicle drivers that take plant_sim's place (``driver:=`` of the launch file);
* ``EXECUTABLES``: every node's console script (``ros2 run auv_ppsmc <name>``), each the
  ``main()`` of ``auv_ppsmc.nodes.<name>``;
* ``CONTROL_CHAIN`` and :func:`chain_parameters`: the processes that get the real-time settings
  in real time, and those settings as node parameters.
"""

RECORDER = 'recorder'
#: The five nodes of the control graph (without the recorder), in start order.
NODES = ('reference', 'observer', 'controller', 'allocator', 'plant_sim')
GRAPH = (RECORDER,) + NODES
ALL_NODES = GRAPH
DRIVERS = ('bluerov2_driver',)
EXECUTABLES = GRAPH + DRIVERS
#: The control chain: the processes that get SCHED_FIFO and the CPU wake-up latency in real
#: time (a driver in plant_sim's place gets them too); the recorder and the reference do not.
CONTROL_CHAIN = ('plant_sim', 'observer', 'controller', 'allocator')


def chain_parameters(priority, cpu_latency_us):
    """The control chain's real-time node parameters: ``realtime.priority`` when > 0,
    ``realtime.cpu_latency_us`` when >= 0 (empty: neither is asked)."""
    chain = {}
    if priority:
        chain['realtime.priority'] = int(priority)
    if cpu_latency_us is not None and cpu_latency_us >= 0:
        chain['realtime.cpu_latency_us'] = int(cpu_latency_us)
    return chain
