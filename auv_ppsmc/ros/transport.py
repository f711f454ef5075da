"""Fast DDS's transports of the real-time graph: UDP on loopback, no shared memory.

In: the environment the nodes would get. Out: the variables to add to it
(:func:`realtime_environment`), and the Fast DDS profile they point to (:data:`LOOPBACK_UDP_XML`,
written by :func:`write_profile`). Nothing here imports rclpy.

* The user chose the transports (``FASTDDS_BUILTIN_TRANSPORTS`` or
  ``FASTRTPS_DEFAULT_PROFILES_FILE`` set): nothing is added.
* Discovery kept to this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, what
  ``auv-ppsmc launch`` sets by default): rmw_fastrtps then sets the transports itself (shared
  memory and loopback UDP) and ignores both variables, so the nodes get the loopback-only UDP
  profile and ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``, which lets rmw use the profile. The
  profile binds every socket to 127.0.0.1: nothing leaves the machine, as with LOCALHOST.
* Otherwise: ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``.

Why not shared memory, and the measurements: docs/realtime.md (the transport row).
"""

import os
from pathlib import Path

#: The built-in transports outside LOCALHOST discovery.
REALTIME_TRANSPORTS = 'UDPv4'
#: File name of the profile in the folder given to :func:`write_profile`.
PROFILE_NAME = 'fastdds_loopback_udp.xml'
#: A default participant profile: one UDPv4 transport on 127.0.0.1, no built-in transports.
LOOPBACK_UDP_XML = """<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>auv_ppsmc_loopback_udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="auv_ppsmc_loopback_udp" is_default_profile="true">
      <rtps>
        <userTransports><transport_id>auv_ppsmc_loopback_udp</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
"""


def user_chose_transports(environ):
    """Whether ``environ`` sets Fast DDS's transports itself."""
    return bool(environ.get('FASTDDS_BUILTIN_TRANSPORTS')
                or environ.get('FASTRTPS_DEFAULT_PROFILES_FILE'))


def write_profile(folder):
    """Write :data:`LOOPBACK_UDP_XML` into ``folder`` (atomically) and return its path."""
    path = Path(folder) / PROFILE_NAME
    tmp = path.with_name(f'.{PROFILE_NAME}.{os.getpid()}')
    tmp.write_text(LOOPBACK_UDP_XML, encoding='utf-8')
    os.replace(tmp, path)
    return str(path)


def realtime_environment(environ, folder):
    """The variables to add to ``environ`` (a dict, maybe empty) for the real-time transports;
    the profile, when needed, is written into ``folder``."""
    if user_chose_transports(environ):
        return {}
    if environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').upper() == 'LOCALHOST':
        return {'FASTRTPS_DEFAULT_PROFILES_FILE': write_profile(folder),
                'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
    return {'FASTDDS_BUILTIN_TRANSPORTS': REALTIME_TRANSPORTS}
