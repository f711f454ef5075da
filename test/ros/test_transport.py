"""The real-time graph's transports (auv_ppsmc.ros.transport): UDP on loopback, never shared
memory, and still localhost only.

* The environment the launcher and the launch file give: the user's transports kept; with
  LOCALHOST discovery the loopback-UDP profile (one UDPv4 transport bound to 127.0.0.1, no
  built-in transports) and the SUBNET range that lets rmw_fastrtps use it; else UDPv4.
* In a real process with the launcher's real-time environment: only UDP receive threads (no
  ``dds.shm``), no shared-memory port mapped, and messages still flow both ways with this test's
  own participant, which runs with LOCALHOST discovery (as the launcher's monitor does).
"""

import os
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

from auv_ppsmc.ros import graph, transport

NS = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}

CHILD = r'''
import os, sys, time
import rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node('transport_probe')
pub = node.create_publisher(String, '/transport_probe/out', 10)
def answer(msg):
    tasks = [open(f'/proc/self/task/{t}/comm').read().strip()
             for t in os.listdir('/proc/self/task')]
    maps = open('/proc/self/maps').read()
    pub.publish(String(data=' '.join(tasks) + ' | shm_ports=' + str(maps.count('fastrtps_port'))))
node.create_subscription(String, '/transport_probe/in', answer, 10)
end = time.monotonic() + 60
while rclpy.ok() and time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
'''


def test_environment_keeps_the_users_choice_and_else_gives_loopback_udp(tmp_path):
    for chosen in ({'FASTDDS_BUILTIN_TRANSPORTS': 'SHM'},
                   {'FASTRTPS_DEFAULT_PROFILES_FILE': '/x.xml',
                    'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}):
        assert transport.realtime_environment(chosen, tmp_path) == {}
    assert transport.realtime_environment({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'},
                                          tmp_path) == {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}
    extra = transport.realtime_environment({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'localhost'},
                                           tmp_path)
    assert extra['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    root = ET.parse(extra['FASTRTPS_DEFAULT_PROFILES_FILE']).getroot()
    (descriptor,) = root.findall('.//f:transport_descriptor', NS)
    assert descriptor.find('f:type', NS).text == 'UDPv4'
    assert [a.text for a in descriptor.findall('f:interfaceWhiteList/f:address', NS)] == [
        '127.0.0.1']
    (participant,) = root.findall('.//f:participant', NS)
    assert participant.get('is_default_profile') == 'true'
    assert participant.find('f:rtps/f:useBuiltinTransports', NS).text == 'false'
    assert [t.text for t in participant.findall('f:rtps/f:userTransports/f:transport_id',
                                                NS)] == [descriptor.find('f:transport_id',
                                                                         NS).text]


def test_lockstep_children_keep_fast_dds_defaults(tmp_path, monkeypatch):
    monkeypatch.delenv('FASTDDS_BUILTIN_TRANSPORTS', raising=False)
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE', raising=False)
    env = graph.child_environment(42, tmp_path)
    assert 'FASTDDS_BUILTIN_TRANSPORTS' not in env
    assert 'FASTRTPS_DEFAULT_PROFILES_FILE' not in env


def test_real_time_child_uses_loopback_udp_only_and_talks_to_a_localhost_peer(
        tmp_path, monkeypatch, ros_context):
    from std_msgs.msg import String
    import rclpy
    context, domain = ros_context
    monkeypatch.delenv('FASTDDS_BUILTIN_TRANSPORTS', raising=False)
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE', raising=False)
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'     # this process's
    env = graph.child_environment(domain, tmp_path / 'log', real_time=True)
    child = subprocess.Popen([sys.executable, '-c', CHILD], env=env)
    node = rclpy.create_node('transport_test', context=context)
    answers = []
    node.create_subscription(String, '/transport_probe/out', lambda m: answers.append(m.data),
                             10)
    pub = node.create_publisher(String, '/transport_probe/in', 10)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        end = time.monotonic() + 45
        while not answers and time.monotonic() < end and child.poll() is None:
            pub.publish(String(data='which transports?'))
            executor.spin_once(timeout_sec=0.2)
    finally:
        child.kill()
        child.wait()
        node.destroy_node()
    assert answers, 'no answer from the real-time child: the two participants never matched'
    threads, shm = answers[0].split(' | ')
    names = threads.split()
    assert any(n.startswith('dds.udp') for n in names), names
    assert not any(n.startswith('dds.shm') for n in names), names
    assert shm == 'shm_ports=0', answers[0]
