"""Graph YAML parsing and validation (pure: no ROS)."""
import importlib.metadata
from pathlib import Path

import pytest
import yaml

from ar_tracking.launch.graph import GraphError, check_param_file, load_graph, yaml_value

REPO = Path(__file__).resolve().parents[1]
RELAY_PARAMS = str(REPO / 'params' / 'relay.yaml')


def write(folder: Path, document, name='graph.yaml') -> Path:
    path = folder / name
    path.write_text(document if isinstance(document, str) else yaml.safe_dump(document))
    return path


def test_a_full_node_entry_becomes_its_ros_args(tmp_path):
    write(tmp_path, {'/**': {'ros__parameters': {'qos_depth': 3}}}, 'local.yaml')
    graph = load_graph(write(tmp_path, {'nodes': [{
        'executable': 'relay', 'name': 'relay_a', 'namespace': 'demo/', 'param_files': [RELAY_PARAMS, 'local.yaml'],
        'parameters': {'message_type': 'sensor_msgs/msg/Image', 'reliable': False},
        'remaps': {'input': '/camera/image_raw', 'output': 'image_out'}, 'respawn': True, 'respawn_delay': 2}]}))
    (node,) = graph.nodes
    assert node.fqn == '/demo/relay_a'
    assert node.executable.entry_point == 'ar_tracking.nodes.relay:main'
    assert node.param_files == (Path(RELAY_PARAMS), (tmp_path / 'local.yaml').resolve())
    assert (node.respawn, node.respawn_delay_s) == (True, 2.0)
    assert node.ros_args() == [
        '--ros-args', '-r', '__node:=relay_a', '-r', '__ns:=/demo',
        '--params-file', RELAY_PARAMS, '--params-file', str((tmp_path / 'local.yaml').resolve()),
        '-p', 'message_type:=sensor_msgs/msg/Image', '-p', 'reliable:=false',
        '-r', 'input:=/camera/image_raw', '-r', 'output:=image_out']


def test_defaults_name_the_node_after_its_executable(tmp_path):
    (node,) = load_graph(write(tmp_path, {'nodes': [{'executable': 'relay'}]})).nodes
    assert (node.fqn, node.param_files, node.parameters, node.remaps, node.respawn) == ('/relay', (), {}, {}, False)


@pytest.mark.parametrize('value', ['std_msgs/msg/String', 'true', '3', '', 'a: b', True, 3, -2.5, 1e-9,
                                   [1, 2], [0.5, 1.5], ['x', 'y z'], [True, False]])
def test_a_parameter_value_survives_the_command_line(value):
    # rcl parses `-p name:=value` as one YAML value, as yaml.safe_load does.
    assert yaml.safe_load(yaml_value(value)) == value


# Parameter files next to every BAD_GRAPHS graph.
PARAM_FILES = {
    'typo_relay.yaml': {'relay': {'ros__parameters': {'message_type': 'std_msgs/msg/String', 'qos_dept': 5}}},
    'typo_fqn.yaml': {'/relay': {'ros__parameters': {'relaible': True}}},
    'typo_nested.yaml': {'demo': {'relay_a': {'ros__parameters': {'frame_rate_hz': 30.0}}}},
    'typo_ns_key.yaml': {'/demo/relay_a': {'ros__parameters': {'mesage_type': 'std_msgs/msg/String'}}},
}

BAD_GRAPHS = [
    # (what is wrong, graph document, words the error must contain)
    ('not a mapping', '- executable: relay', 'non-empty list "nodes"'),
    ('no nodes', {'nodes': []}, 'non-empty list "nodes"'),
    ('stray top-level key', {'nodes': [{'executable': 'relay'}], 'node': []}, 'unknown top-level key(s) node'),
    ('broken YAML', 'nodes: [', 'not valid YAML'),
    ('no executable', {'nodes': [{'name': 'a'}]}, 'node 1: "executable" (a string) is required'),
    ('unknown executable', {'nodes': [{'executable': 'no_such_node'}]}, "unknown executable 'no_such_node'"),
    ('entry point of no module', {'nodes': [{'executable': 'no.such.module:main'}]},
     'module no.such.module not found'),
    ('entry point without a name', {'nodes': [{'executable': 'ar_tracking.nodes.relay:main'}]},
     '"name" is required with an entry point'),
    ('typo in a key', {'nodes': [{'executable': 'relay', 'remap': {}}]}, 'unknown key(s) remap'),
    ('bad node name', {'nodes': [{'executable': 'relay', 'name': 'relay-a'}]}, "name 'relay-a' is not a valid"),
    ('bad namespace', {'nodes': [{'executable': 'relay', 'namespace': '/a//b'}]}, "namespace '/a//b'"),
    ('missing param file', {'nodes': [{'executable': 'relay', 'param_files': ['absent.yaml']}]},
     'node relay: parameter file'),
    ('parameter of no ROS type', {'nodes': [{'executable': 'relay', 'parameters': {'x': {'a': 1}}}]},
     'parameter x ='),
    ('mixed list parameter', {'nodes': [{'executable': 'relay', 'parameters': {'x': [1, 'a']}}]}, 'parameter x ='),
    ('misspelt parameter', {'nodes': [{'executable': 'relay', 'parameters': {'qos_dept': 3}}]},
     "node relay: unknown parameter 'qos_dept'; did you mean 'qos_depth'?"),
    ('parameter the node lacks', {'nodes': [{'executable': 'relay', 'parameters': {'frame_rate_hz': 30.0}}]},
     "node relay: unknown parameter 'frame_rate_hz'; known to relay: diagnostics_period_s, message_type, qos_depth, "
     'reliable, start_type_description_service, use_sim_time'),
    # The same typos in the node's own section of a param file passed --dry-run.
    ('misspelt parameter in its param file', {'nodes': [{'executable': 'relay', 'param_files': ['typo_relay.yaml']}]},
     "node relay: parameter file {tmp}/typo_relay.yaml: unknown parameter 'qos_dept'; did you mean 'qos_depth'?"),
    ('misspelt parameter under its full name in a param file',
     {'nodes': [{'executable': 'relay', 'param_files': ['typo_fqn.yaml']}]},
     "node relay: parameter file {tmp}/typo_fqn.yaml: unknown parameter 'relaible'; did you mean 'reliable'?"),
    ('param file parameter the namespaced node lacks',
     {'nodes': [{'executable': 'relay', 'name': 'relay_a', 'namespace': '/demo', 'param_files': ['typo_nested.yaml']}]},
     "node relay_a: parameter file {tmp}/typo_nested.yaml: unknown parameter 'frame_rate_hz'; known to relay: "
     'diagnostics_period_s, message_type, qos_depth, reliable, start_type_description_service, use_sim_time'),
    ('misspelt parameter under /ns/name in a param file',
     {'nodes': [{'executable': 'relay', 'name': 'relay_a', 'namespace': 'demo', 'param_files': ['typo_ns_key.yaml']}]},
     "node relay_a: parameter file {tmp}/typo_ns_key.yaml: unknown parameter 'mesage_type'; "
     "did you mean 'message_type'?"),
    # rcl hands a node only its own section and the wildcard ones: the demo graph's renamed tag_tracker was given
    # marker_tracker.yaml, of which nothing reached it.
    ('param file with no section for the renamed node',
     {'nodes': [{'executable': 'relay', 'name': 'relay_b', 'param_files': ['typo_relay.yaml']}]},
     'node relay_b: parameter file {tmp}/typo_relay.yaml has no section for node /relay_b (only for /relay): '
     'none of it would reach the node'),
    ('bad remap', {'nodes': [{'executable': 'relay', 'remaps': {'input': 'a b'}}]}, "remap 'input' -> 'a b'"),
    ('respawn not a bool', {'nodes': [{'executable': 'relay', 'respawn': 'yes'}]}, 'respawn must be true or false'),
    ('negative delay', {'nodes': [{'executable': 'relay', 'respawn_delay': -1}]}, 'respawn_delay must be'),
    ('duplicate names', {'nodes': [{'executable': 'relay', 'namespace': '/x'},
                                   {'executable': 'ar_tracking.nodes.relay:main', 'name': 'relay', 'namespace': '/x'}]},
     'two nodes are named /x/relay (nodes 1 and 2)'),
]


@pytest.mark.parametrize('what, document, words', BAD_GRAPHS, ids=[b[0] for b in BAD_GRAPHS])
def test_a_bad_graph_is_one_error_naming_the_file(tmp_path, what, document, words):
    for name, params in PARAM_FILES.items():
        write(tmp_path, params, name)
    path = write(tmp_path, document)
    with pytest.raises(GraphError) as error:
        load_graph(path)
    assert str(path) in str(error.value)
    assert words.format(tmp=tmp_path.resolve()) in str(error.value)
    assert '\n' not in str(error.value)


def test_a_missing_graph_file_is_a_graph_error(tmp_path):
    with pytest.raises(GraphError, match='not found'):
        load_graph(tmp_path / 'absent.yaml')


BAD_PARAM_FILES = [
    ('empty', '', 'expected "<node name or /**>: ros__parameters'),
    ('no ros__parameters', {'relay': {'message_type': 'x'}}, 'relay/message_type has no ros__parameters'),
    ('parameters not a mapping', {'/**': {'ros__parameters': [1]}}, '/**/ros__parameters must be a mapping'),
]


@pytest.mark.parametrize('what, document, words', BAD_PARAM_FILES, ids=[b[0] for b in BAD_PARAM_FILES])
def test_a_bad_param_file_is_named(tmp_path, what, document, words):
    path = write(tmp_path, document, 'params.yaml')
    with pytest.raises(GraphError) as error:
        check_param_file(path)
    assert str(path) in str(error.value) and words in str(error.value)


def test_only_the_param_file_sections_of_the_node_itself_are_checked_against_it(tmp_path):
    write(tmp_path, {'/**': {'ros__parameters': {'shared_by_all': 1}},         # any node's: rclpy hands them to all
                     'marker_tracker': {'ros__parameters': {'dictionary': 'DICT_4X4_50'}},
                     'relay': {'ros__parameters': {'qos_dept': 5}},            # rclpy applies it to /relay only
                     '/demo/*': {'ros__parameters': {'also_shared': 1}}}, 'shared.yaml')
    graph = load_graph(write(tmp_path, {'nodes': [
        {'executable': 'relay', 'namespace': '/demo', 'param_files': ['shared.yaml']},
        {'executable': 'marker_tracker', 'param_files': ['shared.yaml']}]}))
    assert [n.fqn for n in graph.nodes] == ['/demo/relay', '/marker_tracker']


def test_namespaced_param_files_are_accepted(tmp_path):
    check_param_file(write(tmp_path, {'camera': {'camera_capture': {'ros__parameters': {'rate_hz': 30.0}}}}, 'p.yaml'))


def test_every_param_file_of_the_package_is_a_ros_parameter_file():
    for path in sorted((REPO / 'params').glob('*.yaml')):
        if not path.name.endswith('.launch.yaml'):
            check_param_file(path)



def test_the_stack_graph_names_every_node_of_the_package_with_its_param_file():
    document = yaml.safe_load((REPO / 'params' / 'stack.launch.yaml').read_text())
    package_nodes = {ep.name for ep in importlib.metadata.distribution('ar_tracking').entry_points
                     if ep.group == 'console_scripts' and ep.value.startswith('ar_tracking.nodes.')}
    tooling = {'relay', 'bag_player', 'bag_recorder'}     # not part of the tracking stack
    assert {node['executable'] for node in document['nodes']} == package_nodes - tooling
    for node in document['nodes']:
        assert node['param_files'] == [f"{node['executable']}.yaml"]


def test_the_stack_graph_loads_once_every_node_has_its_param_file():
    stack = REPO / 'params' / 'stack.launch.yaml'
    missing = [f"params/{n['executable']}.yaml" for n in yaml.safe_load(stack.read_text())['nodes']
               if not (REPO / 'params' / f"{n['executable']}.yaml").is_file()]
    if missing:
        pytest.skip(f'not written yet by its node owner: {", ".join(missing)}')
    graph = load_graph(stack)
    assert [n.fqn for n in graph.nodes] == ['/camera/camera_capture', '/marker_tracker', '/markerless_tracker',
                                            '/imu_ekf', '/fusion', '/overlay']


def test_dirname_in_parameter_strings_is_the_graph_folder(tmp_path):
    from ar_tracking.launch.graph import load_graph
    (tmp_path / 'g.yaml').write_text('nodes:\n  - executable: markerless_tracker\n    parameters: '
                                     '{cache_dir: "$(dirname)/x", detect_budget: 3, model_files: ["$(dirname)/a"]}\n')
    spec = load_graph(tmp_path / 'g.yaml').nodes[0]
    assert spec.parameters == {'cache_dir': f'{tmp_path.resolve()}/x', 'detect_budget': 3,
                               'model_files': [f'{tmp_path.resolve()}/a']}


def test_rclpy_s_own_parameters_and_any_of_another_package_s_node_pass(tmp_path, monkeypatch):
    (tmp_path / 'outside_node.py').write_text('def main():\n    pass\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    graph = write(tmp_path, {'nodes': [
        {'executable': 'relay', 'parameters': {'use_sim_time': True}},
        {'executable': 'outside_node:main', 'name': 'outside', 'parameters': {'anything': 1}}]})
    assert [n.parameters for n in load_graph(graph).nodes] == [{'use_sim_time': True}, {'anything': 1}]
