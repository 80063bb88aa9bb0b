"""The layering the package promises: cores know nothing of ROS; only msg_adapters builds messages."""
import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / 'ar_tracking'
# ROS glue by design: nodes, the in-process launcher, the replay harness, the demo runner, bag play/record.
GLUE = {'nodes', 'testing'}
GLUE_FILES = {'launch/in_process.py', 'demo/run.py', 'cli/bag_play.py', 'cli/bag_record.py'}


def _modules():
    for path in sorted(PACKAGE.rglob('*.py')):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel.split('/')[0] in GLUE or rel in GLUE_FILES:
            continue
        yield rel, ast.parse(path.read_text())


def _top_level_imports(tree):
    """Imports executed at module import time (a function-local import is a deliberate lazy one)."""
    for node in tree.body:
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield node.module


@pytest.mark.parametrize('rel,tree', list(_modules()), ids=lambda v: v if isinstance(v, str) else '')
def test_cores_import_no_rclpy(rel, tree):
    ros = [name for name in _top_level_imports(tree) if name.split('.')[0] == 'rclpy']
    assert not ros, f'ar_tracking/{rel} imports {ros}: cores must stay free of ROS'


def test_only_msg_adapters_build_messages_through_the_factory():
    offenders = []
    for path in PACKAGE.rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr == 'new' and \
                    isinstance(node.value, ast.Name) and node.value.id == 'RCLPY':
                offenders.append(path.relative_to(PACKAGE).as_posix())
    assert not offenders, f'messages built outside msg_adapters in {sorted(set(offenders))}'
