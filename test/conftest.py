"""Session-wide environment for the tests, set when pytest loads this file (before rclpy loads).

* ``AMENT_PREFIX_PATH``: the venv's prefix if unset (ament_index_python raises without it).
* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: discovery stays on loopback.
* ``ROS_LOG_DIR``: a temporary folder, removed at the end of the session (not ~/.ros/log).
* ``ROS_DOMAIN_ID``: a non-zero default, in case a test or a child process forgets its own
  (isolated tests still pass their own ``domain_id``).
* ``RMW_IMPLEMENTATION`` and ``ROS_LOCALHOST_ONLY`` are removed: only Fast DDS exists here, and
  ROS_LOCALHOST_ONLY is deprecated in Jazzy (it would also fight the discovery range).
* ``AUV_PPSMC_DOMAIN_RANGE``: under pytest-xdist each worker gets its own share of the range
  (default 1-101), so that no two workers' graphs ever share a DDS domain; the tests' domain
  ids and the launcher's random ones both keep to it.

hypothesis (the property tests) runs with the profile ``auv_ppsmc``: derandomized, so every run
tries the same cases (CI stays deterministic), no example database, no per-example deadline
(the first example of a test may compile numba kernels); its caches go to a temporary folder,
removed at the end, not to ``.hypothesis/`` in the tree. ``HYPOTHESIS_PROFILE=explore`` draws
fresh random cases, ten times as many, to hunt for bugs.

Under pytest-xdist every worker loads this file, so each gets its own log folder.

Order: the files in :data:`LONGEST_FIRST` (the longest, measured with ``--junitxml``) are
collected first, in that order, the rest after them as found; pytest.ini's
``--no-loadscope-reorder`` makes pytest-xdist hand the files out in this order, so that the two
workers finish at about the same time (its default order, most tests first, left the single
long drills for the end, one worker idle).
"""

import os
import shutil
import sys
import tempfile

from hypothesis import settings
from hypothesis.configuration import set_hypothesis_home_dir

_HYPOTHESIS_DIR = tempfile.mkdtemp(prefix='auv_ppsmc_hypothesis_')
set_hypothesis_home_dir(_HYPOTHESIS_DIR)
settings.register_profile('auv_ppsmc', derandomize=True, database=None, deadline=None,
                          print_blob=True)
settings.register_profile('explore', parent=settings.get_profile('auv_ppsmc'),
                          derandomize=False, max_examples=1000)
settings.load_profile(os.environ.get('HYPOTHESIS_PROFILE', 'auv_ppsmc'))

_ROS_LOG_DIR = tempfile.mkdtemp(prefix='auv_ppsmc_roslog_')

os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_LOG_DIR'] = _ROS_LOG_DIR
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
for _name in ('RMW_IMPLEMENTATION', 'ROS_LOCALHOST_ONLY'):
    os.environ.pop(_name, None)


def _worker_domain_range():
    """This xdist worker's part of the domain range (the whole range without xdist)."""
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')
    count = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1'))
    if not worker.startswith('gw') or count <= 1:
        return None
    lo, hi = (int(v) for v in os.environ.get('AUV_PPSMC_DOMAIN_RANGE', '1-101').split('-'))
    size = (hi - lo + 1) // count
    if size < 1:
        raise RuntimeError(f'AUV_PPSMC_DOMAIN_RANGE {lo}-{hi} is too small for {count} workers')
    first = lo + int(worker[2:]) * size
    return f'{first}-{first + size - 1}'


_RANGE = _worker_domain_range()
if _RANGE:
    os.environ['AUV_PPSMC_DOMAIN_RANGE'] = _RANGE


#: Test files, longest first (seconds of one worker, 2026-12-22: 71, 58, 50, 45, 42, 41, 35,
#: 34, 28, 23, 20, 19). Only the order of the run depends on it.
LONGEST_FIRST = ('ros/test_launch_report.py', 'ros/test_graph.py', 'ros/test_restart.py',
                 'core/test_analysis.py', 'ros/test_fuzz_nodes.py', 'test_packaging.py',
                 'ros/test_param_fuzz.py', 'ros/test_recorder.py', 'core/test_cluster.py',
                 'ros/test_node_util.py', 'core/test_cli.py', 'ros/test_stop.py')
_TEST_ROOT = os.path.dirname(os.path.abspath(__file__))


def pytest_collection_modifyitems(session, config, items):
    """Collect the files of :data:`LONGEST_FIRST` first (a stable sort: same order within)."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(
        os.path.relpath(str(item.path), _TEST_ROOT).replace(os.sep, '/'), len(rank)))


def pytest_unconfigure(config):
    """Remove this process's ROS log and hypothesis folders."""
    shutil.rmtree(_ROS_LOG_DIR, ignore_errors=True)
    shutil.rmtree(_HYPOTHESIS_DIR, ignore_errors=True)
