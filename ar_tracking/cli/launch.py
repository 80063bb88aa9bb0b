"""`ar-tracking launch GRAPH.yaml [--processes]`: start a node graph, stop it on Ctrl-C/SIGTERM."""
import shlex
import sys
from pathlib import Path

from ar_tracking.cli.main import number
from ar_tracking.launch.graph import load_graph
from ar_tracking.launch.supervisor import STOP_TIMEOUT_S, ProcessSpec, Supervisor


def add_arguments(parser) -> None:
    parser.add_argument('graph', type=Path, help='graph YAML (see params/stack.launch.yaml)')
    parser.add_argument('--processes', action='store_true',
                        help='one process per node (default: all nodes in this process on one executor)')
    parser.add_argument('--stop-timeout', type=number(0), default=STOP_TIMEOUT_S, metavar='S',
                        help=f'--processes: seconds nodes get to exit before SIGTERM (default {STOP_TIMEOUT_S:g})')
    parser.add_argument('--dry-run', action='store_true', help='check the graph and print the node commands only')
    parser.add_argument('--json', action='store_true', help='print one JSON summary on stdout when the graph stops')


def node_command(spec) -> list:
    """The console script if it is installed beside this Python, else this Python calling the entry point."""
    bin_dir = Path(sys.executable).parent
    for script in (bin_dir / spec.executable.name, bin_dir.parent / 'lib' / 'ar_tracking' / spec.executable.name):
        if script.is_file():
            return [str(script)] + spec.ros_args()
    call = (f'import sys; from {spec.executable.module} import {spec.executable.function}; '
            f'sys.exit({spec.executable.function}())')
    return [sys.executable, '-c', call] + spec.ros_args()


def run(args) -> int:
    from ar_tracking.cli.main import print_json
    graph = load_graph(args.graph)
    nodes = [{'name': spec.fqn, 'executable': spec.executable.name, 'command': node_command(spec)}
             for spec in graph.nodes]
    summary = {'graph': str(graph.path), 'mode': 'processes' if args.processes else 'in_process', 'nodes': nodes}
    if args.dry_run:
        if args.json:
            print_json(summary)
        else:
            for node in nodes:
                print(shlex.join(node['command']))
        return 0
    if args.processes:
        supervisor = Supervisor([ProcessSpec(spec.fqn, node_command(spec), spec.respawn, spec.respawn_delay_s)
                                 for spec in graph.nodes], stop_timeout_s=args.stop_timeout)
        code = supervisor.run()
        for node, state in zip(nodes, supervisor.summary()):
            node.update(state)
    else:
        from ar_tracking.launch.in_process import NodeStartError, run_in_process
        try:
            code = run_in_process(graph)
        except NodeStartError as exc:
            if args.json:
                # main() then reports the error on stderr and exits 2.
                print_json({**summary, 'exit_code': 2, 'failed': {'name': exc.node, 'reason': exc.reason}})
            raise
    if args.json:
        print_json({**summary, 'exit_code': code})
    return code
