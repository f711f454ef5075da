"""Security defaults: nothing received is executed or evaluated, discovery stays on localhost.

* A static scan of the package: no eval/exec/compile, no pickle/marshal/shelve, no unsafe YAML
  loaders, no shell commands; the only dynamic imports are the two known ones (a node class
  from a fixed list, a message class whose interface definition is installed).
* Message type names from bags or from the graph never import an arbitrary module.
* The launcher's children get ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the caller set
  another range, never the deprecated ``ROS_LOCALHOST_ONLY``, and a domain id per launch; in
  real time, in LOCALHOST's place, a Fast DDS profile whose only transport is bound to
  127.0.0.1 (its behaviour: test/ros/test_transport.py).
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / 'auv_ppsmc'
FORBIDDEN_CALLS = {'eval', 'exec', 'compile', '__import__', 'execfile'}
FORBIDDEN_MODULES = {'pickle', 'cPickle', 'marshal', 'shelve', 'dill'}
FORBIDDEN_ATTRIBUTES = {('yaml', 'load'), ('yaml', 'unsafe_load'), ('yaml', 'full_load'),
                        ('os', 'system'), ('os', 'popen'), ('os', 'execv'), ('os', 'execvp')}
#: Files allowed to call importlib.import_module, and why.
DYNAMIC_IMPORTS = {
    'ros/bag.py': 'message classes, only for types with an installed .msg definition',
    'ros/topics.py': "message classes of this module's fixed topic table",
    'nodes/__init__.py': "node classes 'auv_ppsmc.nodes.<name>' of the graph's node list",
    'analysis/cluster.py': "the cluster extra's modules (dask, distributed, optuna), named in "
                           'the code, to say which one is missing',
}


def sources():
    return sorted(p for p in PACKAGE.rglob('*.py') if '__pycache__' not in p.parts)


def findings(path, root=PACKAGE):
    tree = ast.parse(path.read_text(encoding='utf-8'), str(path))
    rel = path.relative_to(root).as_posix()
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            func = node.func
            if isinstance(func, ast.Name) and func.id in FORBIDDEN_CALLS:
                out.append(f'{rel}:{node.lineno}: {func.id}()')
            if isinstance(func, ast.Attribute) and isinstance(func.value, ast.Name):
                if (func.value.id, func.attr) in FORBIDDEN_ATTRIBUTES:
                    out.append(f'{rel}:{node.lineno}: {func.value.id}.{func.attr}()')
                if func.attr == 'import_module' and rel not in DYNAMIC_IMPORTS:
                    out.append(f'{rel}:{node.lineno}: importlib.import_module()')
            for kw in node.keywords:
                if kw.arg == 'shell' and not (isinstance(kw.value, ast.Constant)
                                              and kw.value.value is False):
                    out.append(f'{rel}:{node.lineno}: shell=')
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or '']
            for name in names:
                if name.split('.')[0] in FORBIDDEN_MODULES:
                    out.append(f'{rel}:{node.lineno}: import {name}')
    return out


def test_the_package_evaluates_nothing_it_receives():
    files = sources()
    assert len(files) > 20
    bad = [f for path in files for f in findings(path)]
    assert not bad, bad


def test_the_scan_finds_what_it_looks_for(tmp_path):
    sample = tmp_path / 'sample.py'
    sample.write_text('import pickle\nimport yaml\nimport subprocess\neval("1")\n'
                      'yaml.load(open("f"))\nsubprocess.run("ls", shell=True)\n')
    got = findings(sample, tmp_path)
    assert len(got) == 4, got


def test_message_types_need_an_installed_definition():
    from auv_ppsmc.ros.bag import BagReader, MessageDefinitionError
    assert BagReader.message_class('geometry_msgs/msg/PoseStamped').__name__ == 'PoseStamped'
    for name in ('os/msg/system', 'subprocess/msg/Popen', 'json/msg/JSONDecoder'):
        with pytest.raises(MessageDefinitionError):
            BagReader.message_class(name)


def test_launcher_environment_is_localhost_by_default(monkeypatch, tmp_path):
    from auv_ppsmc.ros import graph
    monkeypatch.delenv('ROS_AUTOMATIC_DISCOVERY_RANGE', raising=False)
    monkeypatch.setenv('ROS_LOCALHOST_ONLY', '1')
    env = graph.child_environment(42, tmp_path)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['ROS_DOMAIN_ID'] == '42' and 'ROS_LOCALHOST_ONLY' not in env
    monkeypatch.delenv('FASTDDS_BUILTIN_TRANSPORTS', raising=False)
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE', raising=False)
    real_time = graph.child_environment(42, tmp_path, real_time=True)
    profile = Path(real_time['FASTRTPS_DEFAULT_PROFILES_FILE']).read_text()
    assert '<address>127.0.0.1</address>' in profile and profile.count('<address>') == 1
    assert '<useBuiltinTransports>false</useBuiltinTransports>' in profile
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')        # overridable
    assert graph.child_environment(42, tmp_path)['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
