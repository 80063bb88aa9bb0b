"""`ar-tracking bag record --out BAG TOPIC...`: record topics into a rosbag2 Jazzy bag until Ctrl-C/SIGTERM."""
import signal
import sys
import threading
import time

from ar_tracking.bag.writer import STORAGES
from ar_tracking.cli.main import print_json

# After a stop signal: keep taking what had arrived before it until this long passes with nothing
# more of it, but never longer than DRAIN_LIMIT_S (a recorder far behind its publishers).
DRAIN_QUIET_S = 0.3
DRAIN_LIMIT_S = 2.0


def add_arguments(parser) -> None:
    parser.add_argument('--out', required=True, metavar='BAG', help='bag folder to create (must not exist)')
    parser.add_argument('topics', nargs='+', metavar='TOPIC', help='topics to record')
    parser.add_argument('--storage', choices=sorted(STORAGES), default='sqlite3', help='storage plugin')
    parser.add_argument('--json', action='store_true', help='print a JSON summary of what was recorded')


def run(args) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from ar_tracking.bag.playback import check_topic_name
    from ar_tracking.nodes.bag_player import use_fast_acknowledgements
    from ar_tracking.nodes.bag_recorder import BagRecorder

    for topic in args.topics:
        check_topic_name(topic)

    # Our own handlers, not rclpy's: rclpy's shut the context down at once, losing the
    # messages already delivered to our subscriptions but not yet taken. A second signal
    # skips that drain; the bag is closed either way.
    stop, hurry = threading.Event(), threading.Event()

    def on_signal(*_):
        (hurry if stop.is_set() else stop).set()
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    # A player at rate max waits for our acknowledgements: answer them at once.
    use_fast_acknowledgements()
    rclpy.init(args=['--ros-args'], signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = BagRecorder(parameter_overrides=[
            Parameter('out', value=str(args.out)),
            Parameter('topics', value=list(args.topics)),
            Parameter('storage', value=args.storage)])
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        print(f'recording to {args.out}; Ctrl-C to stop', file=sys.stderr)
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
        node.stop_taking()
        _drain(executor, node, hurry)
        node.close()
        recorded = node.recorded
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    print(f'wrote {args.out}: {sum(recorded.values())} messages', file=sys.stderr)
    if args.json:
        print_json({'bag': str(args.out), 'storage': args.storage, 'recorded': recorded})
    return 0


def _drain(executor, node, hurry: threading.Event) -> None:
    """Take what had arrived before the stop, within DRAIN_LIMIT_S; say so when something may be left."""
    now = started = last_new = time.monotonic()
    seen = node.counts['recorded']
    while now - last_new < DRAIN_QUIET_S:
        if hurry.is_set():
            print('second signal: closing the bag without what is still queued', file=sys.stderr)
            return
        if now - started >= DRAIN_LIMIT_S:
            print(f'still taking queued messages after {DRAIN_LIMIT_S:g} s: closing the bag without the rest',
                  file=sys.stderr)
            return
        executor.spin_once(timeout_sec=0.05)
        now = time.monotonic()
        if node.counts['recorded'] != seen:
            seen, last_new = node.counts['recorded'], now
