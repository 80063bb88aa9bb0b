"""`ar-tracking bag play BAG`: publish a bag's messages with their recorded QoS."""
import os
import select
import sys
from contextlib import contextmanager

from tqdm import tqdm

from ar_tracking.bag.playback import parse_rate, parse_remaps
from ar_tracking.cli.main import number, print_json
from ar_tracking.errors import ArTrackingError

DEFAULT_CLOCK_HZ = 40.0


def add_arguments(parser) -> None:
    parser.add_argument('bag', help='rosbag2 folder or single .db3/.mcap file')
    parser.add_argument('--rate', default='1.0',
                        help="speed factor of recorded time, or 'max': as fast as the subscribers take the "
                             'messages, none dropped (default 1.0)')
    parser.add_argument('--loop', action='store_true', help='start again at the end, until Ctrl-C')
    parser.add_argument('--start-offset', type=number(0), default=0.0, metavar='S', help='skip the first S seconds')
    parser.add_argument('--duration', type=number(0, low_open=True), default=None, metavar='S', help='play only S seconds (bag time)')
    parser.add_argument('--topics', nargs='+', default=[], metavar='TOPIC', help='topics to play (wildcards allowed)')
    parser.add_argument('--exclude', nargs='+', default=[], metavar='TOPIC', help='topics not to play')
    parser.add_argument('--remap', action='extend', nargs='+', default=[], metavar='FROM:=TO',
                        help='publish topic FROM as TO')
    parser.add_argument('--clock', type=number(0, 1000), nargs='?', const=DEFAULT_CLOCK_HZ, default=0.0, metavar='HZ',
                        help=f'publish rosgraph_msgs/Clock on /clock (default {DEFAULT_CLOCK_HZ:g} Hz) for use_sim_time')
    parser.add_argument('--qos-profile-overrides-path', default='', metavar='YAML',
                        help='per-topic QoS overrides: {topic: {reliability: best_effort, durability: '
                             'transient_local, depth: 5}}')
    parser.add_argument('--wait-for-subscribers', type=number(0), default=0.0, metavar='S',
                        help='wait up to S seconds until every played topic has a subscriber')
    parser.add_argument('--start-paused', action='store_true', help='start paused (space resumes)')
    parser.add_argument('--json', action='store_true', help='print a JSON summary of what was published')


@contextmanager
def _keypresses():
    """A function returning the key pressed since the last call (or None); keys only from a terminal."""
    if not sys.stdin.isatty():
        yield lambda: None
        return
    import termios
    import tty
    fd = sys.stdin.fileno()
    saved = termios.tcgetattr(fd)
    tty.setcbreak(fd)
    try:
        yield lambda: os.read(fd, 1) if select.select([fd], [], [], 0)[0] else None
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)


def run(args) -> int:
    rate = parse_rate(args.rate)
    remaps = parse_remaps(args.remap)
    if args.start_paused and not sys.stdin.isatty():
        # Space on a terminal is the only way to resume: paused without one, playback would wait forever.
        raise ArTrackingError('--start-paused: stdin is not a terminal, so no key can resume playback; '
                              'play on a terminal or without --start-paused')
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from ar_tracking.nodes.bag_player import BagPlayer, use_fast_acknowledgements

    parameters = [
        Parameter('bag', value=str(args.bag)),
        Parameter('rate', value=0.0 if rate is None else rate),
        Parameter('loop', value=args.loop),
        Parameter('start_offset_s', value=float(args.start_offset)),
        Parameter('duration_s', value=float(args.duration or 0.0)),
        Parameter('clock_hz', value=float(args.clock)),
        Parameter('qos_overrides_path', value=str(args.qos_profile_overrides_path)),
        Parameter('wait_for_subscribers_s', value=float(args.wait_for_subscribers)),
        Parameter('start_paused', value=args.start_paused),
        Parameter('exit_when_done', value=False),
    ]
    if args.topics:
        parameters.append(Parameter('topics', value=list(args.topics)))
    if args.exclude:
        parameters.append(Parameter('exclude', value=list(args.exclude)))
    ros_args = ['--ros-args'] + [x for source, target in remaps.items() for x in ('-r', f'{source}:={target}')]
    if rate is None:
        use_fast_acknowledgements()
    rclpy.init(args=ros_args)
    node = None
    try:
        node = BagPlayer(parameter_overrides=parameters)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        total = None if args.loop else node.messages_per_pass()
        with _keypresses() as key, tqdm(total=total, unit='msg', desc='play', file=sys.stderr, leave=False) as bar:
            if sys.stdin.isatty():
                print('space: pause / resume', file=sys.stderr)
            while not node.done:
                executor.spin_once(timeout_sec=0.05)
                if key() == b' ':
                    print('paused' if node.toggle_pause() else 'playing', file=sys.stderr)
                bar.update(node.counts['published'] - bar.n)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        summary = None if node is None else {'bag': str(args.bag), 'published': dict(node.published),
                                             'loops': node.loops, 'done': node.done,
                                             'ack_timeouts': node.counts['ack_timeouts']}
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if args.json and summary is not None:
        print_json(summary)
    return 0
