"""Real-time settings of a node: the CPU wake-up latency request (and its refusal)."""

import os
import struct
import sys

import pytest
from rclpy.parameter import Parameter

from auv_ppsmc.nodes.reference import ReferenceNode
from auv_ppsmc.ros.node_util import CPU_LATENCY_DEVICE, CpuLatencyRequest


def _int32(data):
    return struct.unpack('=i', data)[0]


def test_a_request_writes_its_value_and_holds_it_until_closed(tmp_path):
    device = tmp_path / 'cpu_dma_latency'
    device.write_bytes(b'')
    request = CpuLatencyRequest(25, device=str(device))
    assert request.held and request.problem is None
    assert _int32(device.read_bytes()) == 25          # one int32, native order, as the kernel
    request.close()
    request.close()                                    # idempotent
    assert not request.held
    nothing = CpuLatencyRequest(-1, device=str(device))
    assert not nothing.held and nothing.problem is None


def test_a_refused_request_says_why_and_raises_nothing(tmp_path):
    request = CpuLatencyRequest(0, device=str(tmp_path / 'absent'))
    assert not request.held
    assert 'not requested' in request.problem and 'absent' in request.problem
    request.close()


def _kernel_value():
    fd = os.open(CPU_LATENCY_DEVICE, os.O_RDONLY)
    try:
        return _int32(os.read(fd, 4))
    finally:
        os.close(fd)


needs_device = pytest.mark.skipif(
    not sys.platform.startswith('linux') or not os.access(CPU_LATENCY_DEVICE, os.W_OK),
    reason=f'{CPU_LATENCY_DEVICE} not writable here (root only): the request is refused, which '
           'test_a_refused_request_says_why_and_raises_nothing covers')


def _device_open_here():
    """Whether this process has the device open (the request lives while it has)."""
    for fd in os.listdir('/proc/self/fd'):
        try:
            if os.readlink(f'/proc/self/fd/{fd}') == CPU_LATENCY_DEVICE:
                return True
        except OSError:
            continue                                   # closed meanwhile
    return False


@needs_device
def test_the_kernel_applies_the_request_while_it_is_held():
    """While held, the machine's bound is ours (the smallest of all held: another test's
    graph may hold one too, so after the close only that ours is gone is checked)."""
    request = CpuLatencyRequest(0)
    try:
        assert request.held and _kernel_value() == 0 and _device_open_here()
    finally:
        request.close()
    assert not _device_open_here()                     # the kernel drops it with the file


@needs_device
def test_a_node_holds_its_request_while_it_lives(ros_context):
    context, _ = ros_context
    node = ReferenceNode(context=context, parameter_overrides=[
        Parameter('realtime.cpu_latency_us', value=0)])
    try:
        assert node.cpu_latency.held and node.diag.value('cpu_latency_us') == 0
        assert _kernel_value() == 0 and _device_open_here()
    finally:
        node.destroy_node()
    assert not node.cpu_latency.held and not _device_open_here()


def test_a_node_without_the_parameter_asks_nothing_and_a_bad_value_is_refused(ros_context):
    context, _ = ros_context
    node = ReferenceNode(context=context)
    try:
        assert not node.cpu_latency.held and node.diag.value('cpu_latency_us') == -1
    finally:
        node.destroy_node()
    with pytest.raises(ValueError, match='realtime.cpu_latency_us = -2'):
        ReferenceNode(context=context, parameter_overrides=[
            Parameter('realtime.cpu_latency_us', value=-2)])
