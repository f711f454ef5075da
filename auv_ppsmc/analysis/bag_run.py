"""A recorded graph run (a rosbag2/MCAP directory) turned into the same run data and metrics
JSON as an offline run, so ``auv-ppsmc report BAG`` and ``auv-ppsmc sim --json`` compare key by
key.

Samples are the ticks of ``/auv/pose`` (one per control tick, stamped t_k); the other topics are
matched to them by stamp (reference, estimate, ground truth) or, for the unstamped arrays
(thrusts, the simulator's true state), by order when there is one per tick, else by the
recorder's log time (see :func:`_arrays_by_tick`). The
tracking error uses the simulator's true state where the bag has it (as the offline metrics
do), else the measured pose and twist (a real vehicle). Wrenches that carry an
acceleration (the estimate, the simulator's true lumped disturbance) are converted back with the
nominal model at the same pose, exactly inverting what the nodes publish. The allocator's
saturation ratio (``/auv/thrusters/saturation``) gives ``peak_saturation_ratio`` as offline; in
real time that topic is published every ``analysis_period_ticks`` ticks only, so there the peak
is that of the recorded ticks (``null`` when the bag has none).
"""

import json
import os

import numpy as np

from auv_ppsmc import config
from auv_ppsmc.config import AXES
from auv_ppsmc.core import frames
from auv_ppsmc.core.metrics import run_metrics, seen_errors
from auv_ppsmc.core.vehicle import Vehicle
from auv_ppsmc.ros import convert, topics
from auv_ppsmc.ros.bag import BagError, BagReader

PARAMS_FILE = 'config.yaml'      # written into the bag directory by the launcher
LAUNCH_FILE = 'launch.json'      # wall time and command of the launch, if present


def _stamped(reader, topic):
    """{stamp_ns: message} of a stamped topic."""
    out = {}
    for _, type_name, data, _ in reader.messages([topic]):
        msg = BagReader.deserialize(type_name, data)
        out[convert.stamp_to_ns(msg.header.stamp)] = msg
    return out


def _logged(reader, topic):
    """[(log_time_ns, message)] of a topic, in log order."""
    return [(log, BagReader.deserialize(type_name, data))
            for _, type_name, data, log in reader.messages([topic])]


def settings_for_bag(bag_dir, config_paths=(), overrides=()):
    """The run's settings: given files, else the params file the launcher saved in the bag."""
    paths = list(config_paths)
    if not paths:
        saved = os.path.join(bag_dir, PARAMS_FILE)
        paths = [saved] if os.path.isfile(saved) else [config.resolve_config('default')]
    return config.load_settings(paths, overrides)


def read_run(bag_dir, settings):
    """Run data (the keys of analysis.figures.run_data) from a bag."""
    reader = BagReader(bag_dir)
    names = set(reader.topics)
    pose_topic, twist_topic = topics.name('pose'), topics.name('twist')
    if pose_topic not in names or twist_topic not in names:
        raise BagError(f'{bag_dir}: no {pose_topic} / {twist_topic} messages: not a run of '
                       'the auv_ppsmc graph')
    poses, twists = _stamped(reader, pose_topic), _stamped(reader, twist_topic)
    stamps = sorted(s for s in poses if s in twists)
    t0 = stamps[0]
    n = len(stamps)
    eta, nu = np.zeros((n, 6)), np.zeros((n, 6))
    hint = None
    for i, s in enumerate(stamps):
        eta[i] = convert.pose_to_eta(poses[s], psi_hint=hint)
        hint = eta[i, 5]
        nu[i] = convert.twist_to_vec6(twists[s])
    measured = {'eta_meas': eta.copy(), 'nu_meas': nu.copy()}
    state_topic = topics.name('state')
    if state_topic in names:
        x = _arrays_by_tick(_logged(reader, state_topic), stamps, 12)
        ok = np.all(np.isfinite(x), axis=1)
        eta[ok], nu[ok] = x[ok, :6], x[ok, 6:]
    data = {'t': (np.asarray(stamps) - t0) * 1e-9, 'stamps': np.asarray(stamps, np.int64),
            'eta': eta, 'nu': nu,
            'eta_dot': np.einsum('...ij,...j->...i', frames.jacobian(eta), nu),
            'settings': settings, **measured}
    _controller_view(reader, names, stamps, data)
    ref_pose = _stamped(reader, topics.name('reference_pose'))
    ref_twist = _stamped(reader, topics.name('reference_twist'))
    data['eta_d'], data['eta_d_dot'] = np.full((n, 6), np.nan), np.full((n, 6), np.nan)
    hint = None
    for i, s in enumerate(stamps):
        if s in ref_pose:
            data['eta_d'][i] = convert.pose_to_eta(ref_pose[s], psi_hint=hint)
            hint = data['eta_d'][i, 5]
        if s in ref_twist:
            data['eta_d_dot'][i] = convert.twist_to_vec6(ref_twist[s])
    nominal = Vehicle.nominal(settings)
    # each body force back to the earth frame with the pose its node converted it with: the
    # true pose (plant_sim), the observer's own (the state estimate, else the measured pose)
    for key, topic, pose in (('theta', topics.name('true_disturbance'), eta),
                             ('theta_hat', topics.name('estimate'), data['eta_hat'])):
        if topic not in names:
            continue
        msgs = _stamped(reader, topic)
        force = np.array([convert.wrench_to_vec6(msgs[s]) if s in msgs else [np.nan] * 6
                          for s in stamps])
        data[key] = nominal.earth_acceleration_from_body_force(pose, force)
    data['u'] = _arrays_by_tick(_logged(reader, topics.name('thrust')), stamps,
                                len(settings['thrusters.names']))
    data['saturation'] = _arrays_by_tick(_logged(reader, topics.name('saturation')), stamps, 1,
                                         lambda msg: [msg.data])[:, 0]
    return data


def _controller_view(reader, names, stamps, data):
    """What the controller was given: the state estimate (/auv/state_estimate/*, else the
    measured state) as eta_hat, nu_hat, eta_dot_hat, and the PP-SMC's violation and restart
    records from /auv/controller/sliding (when it has them)."""
    eta_hat, nu_hat = data['eta_meas'].copy(), data['nu_meas'].copy()
    pose_topic, twist_topic = topics.name('state_pose'), topics.name('state_twist')
    if pose_topic in names and twist_topic in names:
        poses, twists = _stamped(reader, pose_topic), _stamped(reader, twist_topic)
        hint = None
        for i, s in enumerate(stamps):
            if s in poses and s in twists:
                eta_hat[i] = convert.pose_to_eta(poses[s], psi_hint=hint)
                nu_hat[i] = convert.twist_to_vec6(twists[s])
                hint = eta_hat[i, 5]
            else:
                eta_hat[i] = nu_hat[i] = np.nan
    data['eta_hat'], data['nu_hat'] = eta_hat, nu_hat
    data['eta_dot_hat'] = np.einsum('...ij,...j->...i', frames.jacobian(eta_hat), nu_hat)
    sliding = topics.name('sliding')
    if sliding not in names:
        return
    logged = _logged(reader, sliding)
    if not logged or not logged[0][1].layout.dim:
        return
    label = logged[0][1].layout.dim[0].label.split(':', 1)[-1].split(',')
    keys = {k: [label.index(f'{k}.{a}') for a in AXES] for k in ('violation', 'restarts')
            if all(f'{k}.{a}' in label for a in AXES)}
    if len(keys) < 2:
        return
    values = _arrays_by_tick(logged, stamps, len(label))
    data['violation'] = np.nan_to_num(values[:, keys['violation']]) > 0.5
    data['restarts'] = np.nan_to_num(values[:, keys['restarts']]).astype(np.int64)


def _arrays_by_tick(logged, stamps, count, values=convert.array_from_msg):
    """Row k of an unstamped per-tick topic (``values`` of a message: its first ``count``
    numbers; a Float64MultiArray's data by default).

    With exactly one message per tick (a complete lock-step run) the n-th message is tick n
    (the nodes publish one per tick, in order, on a reliable topic). Otherwise (real time,
    drops) row k is the first message logged in [t_k, t_{k+1}), NaN where there is none.
    """
    u = np.full((len(stamps), count), np.nan)
    if len(logged) == len(stamps):
        for k, (_, msg) in enumerate(logged):
            u[k] = values(msg)[:count]
        return u
    logs = np.array([log for log, _ in logged], dtype=np.int64)
    if len(logs) == 0:
        return u
    edges = np.append(np.asarray(stamps, dtype=np.int64), np.iinfo(np.int64).max)
    first = np.searchsorted(logs, edges[:-1], side='left')
    for k, j in enumerate(first):
        if j < len(logs) and logs[j] < edges[k + 1]:
            u[k] = values(logged[j][1])[:count]
    return u


def bag_metrics(bag_dir, settings, data=None):
    """The metrics JSON of a recorded run (same schema as ``auv-ppsmc sim --json``)."""
    data = read_run(bag_dir, settings) if data is None else data
    e = data['eta'] - data['eta_d']
    e_dot = data['eta_dot'] - data['eta_d_dot']
    theta = data.get('theta', np.zeros_like(e))
    theta_hat = data.get('theta_hat', np.zeros_like(e))
    wall, source = 0.0, 'unknown'
    launch_file = os.path.join(bag_dir, LAUNCH_FILE)
    if os.path.isfile(launch_file):
        with open(launch_file, encoding='utf-8') as f:
            wall, source = float(json.load(f).get('wall_time_s', 0.0)), LAUNCH_FILE
    saturation = np.asarray(data.get('saturation', []), dtype=float)
    recorded = saturation[np.isfinite(saturation)]
    return run_metrics(data['t'], e, e_dot, data['u'], theta, theta_hat, settings,
                       settings['controller.type'], wall,
                       extra={'source': 'bag', 'bag': os.path.abspath(bag_dir),
                              'wall_time_source': source, 'ticks': int(len(data['t'])),
                              'peak_saturation_ratio': (float(recorded.max()) if recorded.size
                                                        else None)},
                       seen=seen_errors(data) if 'eta_hat' in data else None,
                       restarts=data.get('restarts'), violation=data.get('violation'))
