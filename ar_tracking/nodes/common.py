"""What every node shares: parameters with descriptors, diagnostics, bad-input handling, main()."""
import signal
import sys
from collections import Counter

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

from ar_tracking.errors import ArTrackingError
from msg_adapters.diagnostics import DiagnosticRecord, diagnostics_to_msg

# How often the same bad-input warning may reach the log.
BAD_INPUT_LOG_PERIOD_S = 5.0


def declare(node: Node, name: str, default, description: str, *, low=None, high=None, read_only=False):
    """Declare a parameter with its descriptor (and range, where it has one); return its value."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if low is not None or high is not None:
        if isinstance(default, bool) or not isinstance(default, (int, float)):
            raise TypeError(f'parameter {name}: a range needs a numeric default')
        if isinstance(default, int):
            descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=0)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
    return node.declare_parameter(name, default, descriptor).value


class DiagnosedNode(Node):
    """A Node that counts what it did and what it refused, and publishes /diagnostics.

    Bad input never stops a node: ``reject(kind, error)`` logs it (rate-limited), counts
    it, and the caller drops that message and goes on.
    """

    def __init__(self, name: str, **kwargs):
        super().__init__(name, **kwargs)
        self.counts = Counter()
        self.last_error = ''
        period = declare(self, 'diagnostics_period_s', 1.0, 'Period of the /diagnostics summary', low=0.05, high=60.0)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._diag_timer = self.create_timer(period, self.publish_diagnostics)

    def reject(self, kind: str, error: Exception | str) -> None:
        self.counts[f'rejected_{kind}'] += 1
        self.last_error = text = str(error)
        # The cores' reasons often name the input already ("vision: duplicated stamp"): not twice.
        self.get_logger().warning(text if text.startswith(kind) else f'{kind}: {text}',
                                  throttle_duration_sec=BAD_INPUT_LOG_PERIOD_S)

    def diagnostic_values(self) -> dict:
        """Extra key/values for the summary; nodes extend this."""
        return {}

    def diagnostic_level(self) -> str:
        return 'WARN' if any(k.startswith('rejected_') and v for k, v in self.counts.items()) else 'OK'

    def publish_diagnostics(self) -> None:
        values = dict(sorted(self.counts.items()))
        values.update(self.diagnostic_values())
        record = DiagnosticRecord(name=f'{self.get_namespace().rstrip("/")}/{self.get_name()}',
                                  hardware_id=self.get_name(), level=self.diagnostic_level(),
                                  message=self.last_error, values=values)
        self._diag_pub.publish(diagnostics_to_msg([record], self.get_clock().now().nanoseconds))


def _one_line(error) -> str:
    """An error's message on one line: rclpy's name errors quote the name on a second line and draw a caret
    under the bad character on a third; rcl's parse errors add the C source locations."""
    lines = [line.strip() for line in str(error).splitlines()]
    return ' '.join(line for line in lines if line and set(line) != {'^'})


def run_node(node_class, args=None) -> int:
    """The main() of every node: spin until Ctrl-C or an external shutdown, then clean up."""
    try:
        rclpy.init(args=args)
    except (_rclpy.RCLError, _rclpy.UnknownROSArgsError) as exc:
        # The command line's own arguments (a params file that is missing or not YAML, a bad remap).
        reason = f'unknown ROS arguments {exc}' if isinstance(exc, _rclpy.UnknownROSArgsError) else exc
        print(f'{node_class.__name__}: {_one_line(reason)}', file=sys.stderr)
        return 2
    try:
        return _spin(node_class)
    except KeyboardInterrupt:
        # The stopping SIGINT's own KeyboardInterrupt, come after the spin had ended (``_ignore_sigint``).
        return 0


def _spin(node_class) -> int:
    """Build the node and spin it; 0 on a stop, 2 on bad configuration. The clean-up always runs."""
    node = None
    try:
        node = node_class()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        if rclpy.ok():
            raise
        # SIGINT/SIGTERM arrived while the node was still being built: a clean stop, not a crash.
    except (ArTrackingError, ParameterException, NameValidationException) as exc:
        # Bad configuration at start-up (ours, a parameter rclpy refused, or a topic name made of one): one clear
        # line, non-zero exit.
        print(f'{node_class.__name__}: {_one_line(exc)}', file=sys.stderr)
        return 2
    finally:
        _ignore_sigint()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _ignore_sigint() -> None:
    """No SIGINT interrupts the clean-up. rclpy's handler shuts the context down, which ends the spin, and chains
    to Python's, whose KeyboardInterrupt can reach Python only after that, from the same signal: raised in the
    clean-up, it killed a respawned relay by SIGINT (exit -2) instead of letting it stop cleanly. A stop that
    hangs still ends by the launcher's SIGTERM."""
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except KeyboardInterrupt:
        # Installing a handler first runs the one pending: the late KeyboardInterrupt itself.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
