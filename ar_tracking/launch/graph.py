"""A node graph described in YAML, checked completely before anything starts.

    nodes:
      - executable: relay            # console script (setup.py NODES) or 'package.module:function'
        name: relay_a                # default: the console script's name
        namespace: /demo             # default: /
        param_files: [relay.yaml]    # ROS parameter files, relative to the graph file
        parameters: {message_type: std_msgs/msg/String}   # override the files
        remaps: {input: /chatter, output: /chatter_relayed}
        # In parameter strings, $(dirname) is the graph file's folder (as in ROS 2 launch files).
        respawn: false               # --processes: restart the node when it exits
        respawn_delay: 1.0           # seconds before the restart

A mistake (unknown key, executable or parameter, missing or malformed parameter file, invalid or
duplicate name) is one GraphError naming the graph file and the node, raised before any node starts.
"""
import importlib.metadata
import importlib.util
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from ar_tracking.errors import ArTrackingError, nearest_name, read_yaml
from ar_tracking.resources import data_path

NODE_KEYS = {'executable', 'name', 'namespace', 'param_files', 'parameters', 'remaps', 'respawn', 'respawn_delay'}
# ROS 2 name rules (rcl_validate_node_name, rmw_validate_namespace), without the length limits.
NODE_NAME = re.compile(r'^[A-Za-z_][A-Za-z0-9_]*$')
NAMESPACE = re.compile(r'^/$|^(/[A-Za-z_][A-Za-z0-9_]*)+$')
TOPIC = re.compile(r'^(~/?|/)?[A-Za-z_{][A-Za-z0-9_{}~]*(/[A-Za-z_{][A-Za-z0-9_{}]*)*$')
ENTRY_POINT = re.compile(r'^[A-Za-z_][\w.]*:[A-Za-z_]\w*$')
# rclpy declares these on every node itself.
ROS_NODE_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})


class GraphError(ArTrackingError):
    """The graph file cannot be started as written."""


@dataclass(frozen=True)
class Executable:
    """What runs a node: its console-script name (if it has one) and its entry point."""
    name: str           # console script, or the entry point itself when given as module:function
    entry_point: str    # 'package.module:function'

    @property
    def module(self) -> str:
        return self.entry_point.split(':')[0]

    @property
    def function(self) -> str:
        return self.entry_point.split(':')[1]


@dataclass(frozen=True)
class NodeSpec:
    executable: Executable
    name: str
    namespace: str = '/'
    param_files: tuple = ()
    parameters: dict = field(default_factory=dict)
    remaps: dict = field(default_factory=dict)
    respawn: bool = False
    respawn_delay_s: float = 0.0

    @property
    def fqn(self) -> str:
        return f'{self.namespace.rstrip("/")}/{self.name}'

    def ros_args(self) -> list:
        """The node's ``--ros-args`` arguments: name, namespace, parameter files, parameters, remaps."""
        args = ['--ros-args', '-r', f'__node:={self.name}', '-r', f'__ns:={self.namespace}']
        for path in self.param_files:
            args += ['--params-file', str(path)]
        for key, value in self.parameters.items():
            args += ['-p', f'{key}:={yaml_value(value)}']
        for source, target in self.remaps.items():
            args += ['-r', f'{source}:={target}']
        return args


@dataclass(frozen=True)
class Graph:
    path: Path
    nodes: tuple


def yaml_value(value) -> str:
    """A parameter value as the YAML scalar or flow sequence ``-p name:=value`` parses back to it."""
    text = yaml.safe_dump(value, default_flow_style=True, width=math.inf).strip()
    return text[:-len('...')].strip() if text.endswith('...') else text


def console_scripts() -> dict:
    """Console-script name -> entry point, of every installed distribution."""
    return {ep.name: ep.value for ep in importlib.metadata.entry_points(group='console_scripts')}


def resolve_executable(name: str, scripts: dict | None = None) -> Executable:
    if ENTRY_POINT.match(name):
        entry_point = name
    else:
        scripts = console_scripts() if scripts is None else scripts
        if name not in scripts:
            known = ', '.join(sorted(s for s, target in scripts.items() if target.startswith('ar_tracking.nodes.')))
            raise GraphError(f"unknown executable '{name}' (ar_tracking nodes: {known or 'none installed'}; "
                             "or give package.module:function)")
        entry_point = scripts[name].replace(' ', '')
    module = entry_point.split(':')[0]
    try:
        found = importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        found = False
    if not found:
        raise GraphError(f"executable '{name}': module {module} not found")
    return Executable(name, entry_point)


def check_param_file(path: Path) -> dict:
    """A ROS parameter file: a mapping of node names (or /**) to {ros__parameters: {...}}; the names each
    section sets, by the node name it is for as rclpy matches it (/ns/name, / prepended, nesting joined)."""
    if not path.is_file():
        raise GraphError(f'parameter file {path} not found')
    document = read_yaml(path, GraphError, 'parameter file')
    if not isinstance(document, dict) or not document:
        raise GraphError(f'parameter file {path}: expected "<node name or /**>: ros__parameters: ..." at the top')
    sections = {}

    def check(tree, where):
        for key, value in tree.items():
            if key == 'ros__parameters':
                if not isinstance(value, dict):
                    raise GraphError(f'parameter file {path}: {where}ros__parameters must be a mapping')
                sections.setdefault('/' + where.strip('/'), {}).update(value)
            elif isinstance(value, dict):
                check(value, f'{where}{key}/')
            else:
                raise GraphError(f'parameter file {path}: {where}{key} has no ros__parameters')
    check(document, '')
    return sections


def _is_parameter_value(value) -> bool:
    scalar_types = (bool, int, float, str)
    if isinstance(value, scalar_types):
        return True
    if not isinstance(value, list) or not value:
        return False
    # type(), not isinstance: True is an int, and a ROS array holds one type only.
    return len({type(v) for v in value}) == 1 and type(value[0]) in scalar_types


def _node_spec(entry, index: int, folder: Path, scripts: dict) -> NodeSpec:
    if not isinstance(entry, dict):
        raise GraphError(f'node {index + 1}: expected a mapping with at least "executable", got {entry!r}')
    unknown = set(entry) - NODE_KEYS
    if unknown:
        raise GraphError(f'node {index + 1}: unknown key(s) {", ".join(sorted(unknown))} '
                         f'(known: {", ".join(sorted(NODE_KEYS))})')
    if not isinstance(entry.get('executable'), str):
        raise GraphError(f'node {index + 1}: "executable" (a string) is required')
    try:
        executable = resolve_executable(entry['executable'], scripts)
    except GraphError as exc:
        raise GraphError(f'node {index + 1}: {exc}') from None
    if 'name' not in entry and ENTRY_POINT.match(executable.name):
        raise GraphError(f'node {index + 1}: "name" is required with an entry point ({executable.name})')
    name = entry.get('name', executable.name)
    if not isinstance(name, str) or not NODE_NAME.match(name):
        raise GraphError(f'node {index + 1}: name {name!r} is not a valid ROS node name ([A-Za-z_][A-Za-z0-9_]*)')
    where = f'node {name}'
    respawn = entry.get('respawn', False)
    if not isinstance(respawn, bool):
        raise GraphError(f'{where}: respawn must be true or false, got {respawn!r}')
    delay = entry.get('respawn_delay', 0.0)
    if isinstance(delay, bool) or not isinstance(delay, (int, float)) or not 0 <= delay < math.inf:
        raise GraphError(f'{where}: respawn_delay must be a number of seconds >= 0, got {delay!r}')
    namespace = _namespace(entry.get('namespace', '/'), where)
    return NodeSpec(executable, name, namespace,
                    _param_files(entry.get('param_files', []), folder, where, executable,
                                 f'{namespace.rstrip("/")}/{name}'),
                    _substitute(check_parameters(executable, entry.get('parameters', {}), where), folder),
                    _remaps(entry.get('remaps', {}), where), respawn, float(delay))


def _substitute(parameters: dict, folder: Path) -> dict:
    """$(dirname) in string values: files next to the graph, wherever it is started from."""
    def sub(value):
        return value.replace('$(dirname)', str(folder.resolve())) if isinstance(value, str) else value
    return {key: [sub(v) for v in value] if isinstance(value, list) else sub(value)
            for key, value in parameters.items()}


def _namespace(namespace, where: str) -> str:
    if isinstance(namespace, str) and not namespace.startswith('/'):
        namespace = '/' + namespace
    if not isinstance(namespace, str) or not NAMESPACE.match(namespace.rstrip('/') or '/'):
        raise GraphError(f'{where}: namespace {namespace!r} is not a valid ROS namespace (/a/b)')
    return namespace.rstrip('/') or '/'


def _param_files(param_files, folder: Path, where: str, executable: Executable, fqn: str) -> tuple:
    if isinstance(param_files, str):
        param_files = [param_files]
    if not isinstance(param_files, list) or not all(isinstance(p, str) for p in param_files):
        raise GraphError(f'{where}: param_files must be a list of paths')
    paths = tuple((folder / p).resolve() for p in param_files)
    for path in paths:
        try:
            sections = check_param_file(path)
            # rcl hands a node its own section and the wildcard ones (/**), nothing else: a file with neither
            # (the section of the node's default name, when the graph renames it) gives the node nothing.
            if fqn not in sections and not any('*' in key for key in sections):
                raise GraphError(f'parameter file {path} has no section for node {fqn} (only for '
                                 f'{", ".join(sorted(sections))}): none of it would reach the node')
            # Only the node's own section: wildcard ones are handed to every node, each taking its own.
            _check_names(executable, sections.get(fqn, ()), f'parameter file {path}')
        except GraphError as exc:
            raise GraphError(f'{where}: {exc}') from None
    return paths


def node_parameters(executable: Executable) -> frozenset | None:
    """Every parameter one of the package's nodes declares: rclpy's and the keys of its shipped
    params/<node>.yaml, which lists them all (test_nodes_common holds each node to its file). None for
    another package's executable, which ships no such file."""
    package, _, node = executable.module.rpartition('.')
    if package != 'ar_tracking.nodes':
        return None
    return ROS_NODE_PARAMETERS.union(*check_param_file(data_path(f'params/{node}.yaml')).values())


def check_parameters(executable: Executable, parameters, where: str) -> dict:
    """``parameters`` for a node of ``executable``: ROS parameter values, under names the node declares (rcl
    hands a node every name given; one it does not declare is never read and its default stays in place)."""
    if not isinstance(parameters, dict) or not all(isinstance(k, str) for k in parameters):
        raise GraphError(f'{where}: parameters must be a mapping name -> value')
    for key, value in parameters.items():
        if not _is_parameter_value(value):
            raise GraphError(f'{where}: parameter {key} = {value!r}: a ROS parameter is a bool, int, float, '
                             'string or a non-empty list of one of those')
    _check_names(executable, parameters, where)
    return dict(parameters)


def _check_names(executable: Executable, names, where: str) -> None:
    known = node_parameters(executable)
    for key in () if known is None else names:
        if key not in known:
            hint = nearest_name(key, known, f'known to {executable.name}')
            raise GraphError(f'{where}: unknown parameter {key!r}; {hint}')


def _remaps(remaps, where: str) -> dict:
    if not isinstance(remaps, dict):
        raise GraphError(f'{where}: remaps must be a mapping from -> to')
    for source, target in remaps.items():
        if not (isinstance(source, str) and isinstance(target, str) and TOPIC.match(source) and TOPIC.match(target)):
            raise GraphError(f'{where}: remap {source!r} -> {target!r} is not a pair of ROS names')
    return dict(remaps)


def load_graph(path) -> Graph:
    path = Path(path)
    if not path.is_file():
        raise GraphError(f'graph file {path} not found')
    document = read_yaml(path, GraphError, 'graph file')
    if not isinstance(document, dict) or not isinstance(document.get('nodes'), list) or not document['nodes']:
        raise GraphError(f'{path}: expected a mapping with a non-empty list "nodes"')
    extra = set(document) - {'nodes'}
    if extra:
        raise GraphError(f'{path}: unknown top-level key(s) {", ".join(sorted(extra))} (only "nodes")')
    scripts = console_scripts()
    nodes = []
    for index, entry in enumerate(document['nodes']):
        try:
            nodes.append(_node_spec(entry, index, path.parent, scripts))
        except GraphError as exc:
            raise GraphError(f'{path}: {exc}') from None
    seen = {}
    for index, node in enumerate(nodes):
        if node.fqn in seen:
            raise GraphError(f'{path}: two nodes are named {node.fqn} (nodes {seen[node.fqn] + 1} and '
                             f'{index + 1}); give one a different name or namespace')
        seen[node.fqn] = index
    return Graph(path, tuple(nodes))
