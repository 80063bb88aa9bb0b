"""The whole graph in this process, on one executor: node classes built from their entry points.

Each node gets the same ``--ros-args`` as its own process would (``NodeSpec.ros_args``) as
its ``cli_args``, so names, parameter files (with ``/**`` and per-name sections), parameters
and remaps mean exactly the same in both modes.
"""
import importlib
import inspect
import sys
import traceback

import rclpy
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from ar_tracking.errors import ArTrackingError
from ar_tracking.launch.graph import Executable, GraphError


class NodeStartError(GraphError):
    """A node of the graph refused its configuration as it was built (the nodes before it had started)."""

    def __init__(self, node: str, reason: str):
        super().__init__(f'{node} failed to start: {reason}')
        self.node, self.reason = node, reason


def node_class(executable: Executable) -> type:
    """The one Node subclass defined in the entry point's module (``main`` is ``run_node(ThatClass)``)."""
    try:
        module = importlib.import_module(executable.module)
    except ImportError as exc:
        raise GraphError(f"executable '{executable.name}': importing {executable.module} failed: {exc}") from None
    classes = [obj for obj in vars(module).values()
               if inspect.isclass(obj) and issubclass(obj, Node) and obj.__module__ == module.__name__]
    if len(classes) != 1:
        found = ', '.join(c.__name__ for c in classes) or 'none'
        raise GraphError(f"executable '{executable.name}': {executable.module} must define exactly one "
                         f'Node subclass to run in-process (found {found}); use --processes')
    cls = classes[0]
    params = inspect.signature(cls).parameters.values()
    if not any(p.kind is p.VAR_KEYWORD for p in params):
        raise GraphError(f"executable '{executable.name}': {cls.__name__}.__init__ must take **kwargs and pass "
                         'them to Node, so the launcher can name, remap and parameterize it')
    return cls


def run_in_process(graph, log=None) -> int:
    """Spin every node of ``graph`` on one executor until SIGINT/SIGTERM (0) or an error (1)."""
    log = log or (lambda text: print(f'[launch] {text}', file=sys.stderr, flush=True))
    classes = [node_class(spec.executable) for spec in graph.nodes]  # every import error before any node
    for spec in graph.nodes:
        if spec.respawn:
            log(f'{spec.fqn}: respawn applies to --processes only; in one process a failing node stops the graph')
    rclpy.init()
    executor = SingleThreadedExecutor()
    nodes = []
    try:
        for spec, cls in zip(graph.nodes, classes):
            try:
                node = cls(cli_args=spec.ros_args())
            except (ArTrackingError, ParameterException, NameValidationException) as exc:
                # Configuration the graph got wrong (a parameter's type or range, a remapped name).
                raise NodeStartError(spec.fqn, str(exc).replace('\n', ' ')) from None
            nodes.append(node)
            executor.add_node(node)
            log(f'started {node.get_fully_qualified_name()} ({cls.__name__})')
        executor.spin()  # returns once a signal has shut the context down
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except GraphError:
        raise
    except Exception:  # noqa: BLE001 -- a callback raised: report it, stop the graph
        # With the context already shut down, it is a signal that caught a callback mid-publish: a clean stop.
        if rclpy.ok():
            log('a node raised, stopping the graph:\n' + traceback.format_exc().rstrip())
            return 1
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    log(f'stopped {len(nodes)} nodes')
    return 0
