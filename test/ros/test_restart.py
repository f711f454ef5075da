"""Process faults in the running graph: the controller, then the observer, killed with SIGKILL
mid-run and respawned by the launcher with the same command line (tooling.drills).

Real-time mode, because that is where a restart can work: the plant keeps moving while a node is
gone, the allocator holds the last thrust for the grace time and then zero, and the new process
joins the running graph. (In lock-step the plant waits for the tick the dead node never answers;
see auv_ppsmc.ros.graph.) Checked from the bag, as behaviour (the times are measured by
bench/safety_report.py, not asserted here): zero thrust while each node is gone and nothing
else, an ERROR status naming the stale input, commands again only after the respawn, and the
tracking error back inside the final funnel width before the segment ends (each segment lasts
T_a + 2 s after the node's return, however long a loaded machine takes to respawn it).
"""

import json
from pathlib import Path

import pytest

from tooling.drills import restart_drill

pytestmark = pytest.mark.timeout(300)

REPO = Path(__file__).resolve().parents[2]
CONFIG = str(REPO / 'config' / 'default.yaml')


def test_controller_and_observer_killed_and_respawned(tmp_path, ros_domain_id):
    result, report = restart_drill(CONFIG, tmp_path, ros_domain_id)
    print(json.dumps(report))
    assert result.exit_status == 0, result.reason
    assert result.reason == 'restart drill: done', result.reason     # every kill was made
    assert result.restarts == {'controller': 1, 'observer': 1}
    assert all(code == 0 for code in result.return_codes.values()), result.return_codes
    for name in ('controller', 'observer'):
        r = report[name]
        assert r['zero_thrust_after_s'] is not None, r                # zero thrust came ...
        assert r['commands_again_after_s'] is not None, r             # ... then commands again
        assert r['zero_thrust_after_s'] < r['commands_again_after_s'], r
        assert r['thrust_messages_while_gone'] > 0 and r['nonzero_while_gone'] == 0, r
        assert any(e.startswith('allocator: wrench command stale') for e in
                   r['errors_while_gone']), r
        assert r['inside_sigma_after_return_s'] is not None, r        # back inside the funnel
    assert any(e.startswith('controller: ') and ('stale input: estimate' in e
                                                 or 'state stale' in e)
               for e in report['observer']['errors_while_gone'])
