"""The processes of a launch, seen from outside: which are running, and whether it started."""

from pathlib import Path


def plant_started(run_dir):
    """True once plant_sim of the launch in ``run_dir`` has passed its start barrier (its log
    has the ``start:`` line)."""
    log = Path(run_dir) / 'log' / 'plant_sim.log'
    try:
        return 'start:' in log.read_text(errors='replace')
    except OSError:
        return False


def pids_with(*texts):
    """PIDs of the processes whose command line contains every one of ``texts`` (Linux)."""
    pids = []
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / 'cmdline').read_bytes().replace(b'\0', b' ').decode()
            except OSError:
                continue
            if all(text in cmdline for text in texts):
                pids.append(int(entry.name))
    return pids
