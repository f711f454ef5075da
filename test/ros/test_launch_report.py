"""`auv-ppsmc launch` end to end: lock-step graph, bag, report; its metrics JSON equals
`auv-ppsmc sim --json` of the same configuration key by key (up to float rounding)."""

import json
import math

import pytest

from auv_ppsmc import cli

#: Thrusters that saturate in the first seconds of the default scenario (ratio about 1.2).
WEAK_THRUSTERS = 'thrusters.max_thrust=150.0'
#: Keys that are not results of the run: the wall time (measured, differs from run to run),
#: the offline run's stability warnings (the graph's nodes report them as diagnostics), and
#: the bag report's provenance (source, bag, wall_time_source, ticks).
SKIP = {'wall_time_s', 'warnings', 'source', 'bag', 'wall_time_source', 'ticks'}


def _close(a, b, path=''):
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _close(a[k], b[k], f'{path}.{k}')
    elif isinstance(a, float) and isinstance(b, float):
        assert math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-9), (path, a, b)
    else:
        assert a == b, (path, a, b)


@pytest.mark.timeout(240)
def test_launch_records_and_reports_like_the_offline_simulator(tmp_path, ros_domain_id):
    bag = tmp_path / 'bag'
    rc = cli.main(['launch', '--config', 'config/default.yaml', '--duration', '6',
                   '--bag', str(bag), '--domain-id', str(ros_domain_id)])
    assert rc == 0
    graph = json.loads((bag / 'report' / 'metrics.json').read_text())
    assert (bag / 'report' / 'report.md').is_file()
    assert (bag / 'metadata.yaml').is_file() and (bag / 'config.yaml').is_file()
    assert graph['ticks'] == 601 and graph['funnels_held']

    offline_json = tmp_path / 'offline.json'
    assert cli.main(['sim', '--config', 'config/default.yaml', '--duration', '6',
                     '--json', str(offline_json), '--quiet']) == 0
    offline = json.loads(offline_json.read_text())
    keys = (set(offline) | set(graph)) - SKIP
    _close({k: graph[k] for k in keys}, {k: offline[k] for k in keys})

    from rosbags.rosbag2 import Reader
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts['/auv/pose'] == 601 and counts['/auv/thrusters/command'] == 601


def test_report_of_a_missing_bag_is_one_line(tmp_path, capsys):
    assert cli.main(['report', str(tmp_path / 'none'), '--out', str(tmp_path)]) == 2
    assert 'no such bag' in capsys.readouterr().err


def test_launch_refuses_a_non_empty_bag_folder(tmp_path, capsys):
    (tmp_path / 'x').write_text('keep me')
    assert cli.main(['launch', '--bag', str(tmp_path), '--duration', '1']) == 2
    assert 'not empty' in capsys.readouterr().err
    assert (tmp_path / 'x').read_text() == 'keep me'


@pytest.mark.parametrize('flag, value', [('--stale-timeout-periods', '0'),
                                         ('--late-timeout-periods', '-1'),
                                         ('--cpu-latency-us', '-2')])
def test_launch_refuses_a_bad_node_timeout(tmp_path, capsys, flag, value):
    assert cli.main(['launch', '--bag', str(tmp_path / 'b'), '--duration', '1', flag,
                     value]) == 2
    assert flag in capsys.readouterr().err
    assert not (tmp_path / 'b').exists()


def test_node_timeouts_reach_every_node_through_the_graph_file(tmp_path):
    from auv_ppsmc.ros.graph import graph_parameters, write_graph_yaml
    sections = graph_parameters(tmp_path / 'bag', False, node_parameters={
        'stale_timeout_periods': 10.0, 'late_timeout_periods': 0.0})
    write_graph_yaml(tmp_path / 'g.yaml', sections)
    import yaml
    every = yaml.safe_load((tmp_path / 'g.yaml').read_text())['/**']['ros__parameters']
    assert every['stale_timeout_periods'] == 10.0 and every['late_timeout_periods'] == 0.0
    with pytest.raises(ValueError, match='unknown node parameters'):
        graph_parameters(tmp_path / 'bag', False, node_parameters={'rate_hz': 5.0})


def test_the_real_time_settings_reach_the_control_chain_only(tmp_path):
    from auv_ppsmc.ros.graph import CONTROL_CHAIN, graph_parameters
    sections = graph_parameters(tmp_path / 'bag', False, realtime_priority=50, cpu_latency_us=0)
    assert set(sections) == {'/**', 'recorder', *CONTROL_CHAIN}
    for name in CONTROL_CHAIN:
        assert sections[name] == {'realtime.priority': 50, 'realtime.cpu_latency_us': 0}
    sections = graph_parameters(tmp_path / 'bag', False, realtime_priority=0, cpu_latency_us=10)
    assert all(sections[name] == {'realtime.cpu_latency_us': 10} for name in CONTROL_CHAIN)
    sections = graph_parameters(tmp_path / 'bag', False, realtime_priority=0, cpu_latency_us=-1)
    assert set(sections) == {'/**', 'recorder'}


@pytest.mark.timeout(240)
def test_composed_graph_records_and_reports_like_the_offline_simulator(
        tmp_path, ros_domain_id):
    """launch --compose: the six nodes in one process; same metrics as the offline run, every
    per-tick topic once per tick in the bag, one clean exit of the container. With 150 N
    thrusters the allocation saturates (ratio about 1.2), so the saturation path and
    peak_saturation_ratio are compared too."""
    from auv_ppsmc.ros import topics
    from auv_ppsmc.ros.graph import launch
    result = launch(['config/default.yaml'], [WEAK_THRUSTERS], duration=6,
                    bag_dir=tmp_path / 'bag', domain_id=ros_domain_id, compose=True,
                    report=False)
    assert result.exit_status == 0, result.reason
    assert result.return_codes == {'container': 0} and result.ticks == 601
    from rosbags.rosbag2 import Reader
    with Reader(tmp_path / 'bag') as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert all(counts.get(topics.name(k)) == 601 for k in topics.PER_TICK), counts
    assert cli.main(['report', str(tmp_path / 'bag'), '--out', str(tmp_path / 'r'),
                     '--json', str(tmp_path / 'graph.json')]) == 0
    graph = json.loads((tmp_path / 'graph.json').read_text())
    assert graph['peak_saturation_ratio'] > 1.1 and graph['funnels_held']
    assert cli.main(['sim', '--config', 'config/default.yaml', '--duration', '6', '--set',
                     WEAK_THRUSTERS, '--json', str(tmp_path / 'offline.json'), '--quiet']) == 0
    offline = json.loads((tmp_path / 'offline.json').read_text())
    keys = (set(offline) | set(graph)) - SKIP
    _close({k: graph[k] for k in keys}, {k: offline[k] for k in keys})


@pytest.mark.timeout(240)
def test_graph_with_the_estimator_and_typical_sensors_equals_the_offline_run(
        tmp_path, ros_domain_id):
    """config/vehicle.yaml + sensors_typical.yaml (sensor errors in plant_sim, the state
    estimator in the observer), composed: the bag's metrics equal the offline run's, the
    observer's error included (its estimate is a body force converted with the observer's own
    pose, which differs from the true one under sensor errors)."""
    from auv_ppsmc import config
    from auv_ppsmc.analysis.bag_run import bag_metrics
    from auv_ppsmc.ros.graph import launch
    files = [config.resolve_config('vehicle'), config.resolve_config('sensors_typical')]
    result = launch(files, [], duration=3, bag_dir=tmp_path / 'bag',
                    domain_id=ros_domain_id, compose=True, report=False)
    assert result.exit_status == 0, result.reason
    graph = bag_metrics(str(tmp_path / 'bag'),
                        config.load_settings(files).replace(duration_s=3.0))
    assert cli.main(['sim', '--config', files[0], '--config', files[1], '--duration', '3',
                     '--json', str(tmp_path / 'offline.json'), '--quiet']) == 0
    offline = json.loads((tmp_path / 'offline.json').read_text())
    assert offline['observer_error_rms'] > 0
    keys = (set(offline) | set(graph)) - SKIP
    _close({k: graph[k] for k in keys}, {k: offline[k] for k in keys})


def test_compose_refuses_respawn(tmp_path, capsys):
    assert cli.main(['launch', '--compose', '--respawn', 'controller', '--bag',
                     str(tmp_path / 'b'), '--duration', '1']) == 2
    assert '--compose' in capsys.readouterr().err


def test_container_refuses_a_bad_configuration_in_one_line(ros_env):
    """The composed process exits 2 with one line when a node refuses its parameters (here
    the recorder without bag_path), as each node's own process does."""
    import subprocess
    import sys
    done = subprocess.run([sys.executable, '-m', 'auv_ppsmc.nodes.container'], env=ros_env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    errors = [line for line in done.stderr.splitlines() if 'error' in line]
    assert len(errors) == 1 and 'bag_path' in errors[0], done.stderr
