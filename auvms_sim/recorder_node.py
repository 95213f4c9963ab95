"""`recorder`: records ROS topics, serialized, into a rosbag2-compatible MCAP bag (auvms_sim.bag).

It discovers topics periodically and subscribes (``raw=True``: no deserialization) to every topic that matches
its parameters, with a QoS that matches the publishers (reliable if all of them are, transient-local if all of
them are) and a deep queue. Each message is written with its wall-clock receive time as log time. Message counts
per topic go to /diagnostics and to the log at exit. SIGINT and SIGTERM finalize the file (the messages already
received are drained first); after a SIGKILL every complete chunk stays readable (auvms_sim.bag: at most the
last ``max_chunk_age`` s, or ``chunk_size`` bytes, are lost).
"""
import argparse
import importlib
import re
import signal
import sys
import time
from dataclasses import dataclass, field

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from auvms_sim.bag import QOS_ENUMS, BagError, BagWriter, qos_profile
from auvms_sim.nodeutil import make_executor, ros_init_problem

PARAMS_HELP = """\
parameters (--ros-args -p NAME:=VALUE):
  output              bag to write: a path ending in .mcap is one file, any other path a rosbag2 directory
                      (NAME_0.mcap + metadata.yaml); default bags/auvms_<YYYYmmdd_HHMMSS>.mcap
  topics              topic names to record (string list; relative names are in the node namespace)
  regex               record the topics whose full name matches this regular expression too
                      (topics and regex both empty, the default: record every topic)
  exclude_regex       never record topics matching this (default '^/parameter_events$')
  discovery_period    s between topic discovery passes (default 0.5)
  queue_depth         subscription queue depth (default 1000)
  compression         zstd | lz4 | none (default zstd)
  chunk_size          bytes of messages per chunk (default 786432)
  max_chunk_age       s after which an open chunk is written out (default 1.0): the SIGKILL loss bound
  diagnostics_period  s between /diagnostics counts (default 1.0)
  use_sim_time        as every node (stamps of /diagnostics); log times are always wall receive times

example:
  recorder --ros-args -p output:=bags/run.mcap -p "topics:=['/clock', '/auvms/odom']"
"""

DEFAULT_EXCLUDE = '^/parameter_events$'


class ConfigError(ValueError):
    """A bad recorder parameter: the message names the key and the reason."""


@dataclass
class RecorderConfig:
    output: str = ''
    topics: list = field(default_factory=list)
    regex: str = ''
    exclude_regex: str = DEFAULT_EXCLUDE
    discovery_period: float = 0.5
    queue_depth: int = 1000
    compression: str = 'zstd'
    chunk_size: int = 768 * 1024
    max_chunk_age: float = 1.0
    diagnostics_period: float = 1.0

    def validate(self):
        for key in ('regex', 'exclude_regex'):
            try:
                re.compile(getattr(self, key))
            except re.error as exc:
                raise ConfigError(f'{key}: not a regular expression ({exc})') from None
        for key in ('discovery_period', 'max_chunk_age', 'diagnostics_period'):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and value > 0):
                raise ConfigError(f'{key}: must be > 0 s, got {value!r}')
        for key in ('queue_depth', 'chunk_size'):
            value = getattr(self, key)
            if not (isinstance(value, int) and value > 0):
                raise ConfigError(f'{key}: must be a positive integer, got {value!r}')
        if self.compression not in ('zstd', 'lz4', 'none'):
            raise ConfigError(f'compression: must be zstd, lz4 or none, got {self.compression!r}')
        if any(not isinstance(t, str) or not t for t in self.topics):
            raise ConfigError(f'topics: must be non-empty topic names, got {self.topics!r}')
        return self


def default_output():
    return time.strftime('bags/auvms_%Y%m%d_%H%M%S.mcap')


def message_class(type_name):
    """The Python class of 'pkg/msg/Type' (ImportError/AttributeError if it is not installed)."""
    pkg, sub, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{sub}'), name)


def qos_dict(qos):
    """rclpy QoSProfile -> the offered_qos_profiles entry rosbag2 writes (auvms_sim.bag.qos_profile)."""
    def enum(kind, value):
        name = value.name.lower()
        return name if name in QOS_ENUMS[kind] else 'unknown'

    return qos_profile(
        history=enum('history', qos.history), depth=qos.depth,
        reliability=enum('reliability', qos.reliability), durability=enum('durability', qos.durability),
        deadline_ns=qos.deadline.nanoseconds, lifespan_ns=qos.lifespan.nanoseconds,
        liveliness=enum('liveliness', qos.liveliness),
        liveliness_lease_duration_ns=qos.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)


class Recorder(Node):
    """Discovers, subscribes (raw) and writes every wanted topic to a BagWriter."""

    def __init__(self):
        super().__init__('recorder')
        self.config = self._read_parameters()
        cfg = self.config
        self.add_on_set_parameters_callback(self._on_set_parameters)
        ns = self.get_namespace().rstrip('/')
        self._topics = {t if t.startswith('/') else f'{ns}/{t}' for t in cfg.topics}
        self._regex = re.compile(cfg.regex) if cfg.regex else None
        self._exclude = re.compile(cfg.exclude_regex) if cfg.exclude_regex else None
        self.output = cfg.output or default_output()
        self.writer = BagWriter(self.output, compression=cfg.compression, chunk_size=cfg.chunk_size,
                                max_chunk_age=cfg.max_chunk_age,
                                custom_data={'recorder': 'auvms recorder'})
        self.output = self.writer.path
        self.recording = {}  # topic -> Subscription
        self._skipped = set()
        self.write_errors = 0
        self._last_error_log = 0.0
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        wall = Clock(clock_type=ClockType.STEADY_TIME)  # discovery and flushing run on wall time
        self.create_timer(cfg.discovery_period, self.discover, clock=wall)
        self.create_timer(min(0.25, cfg.max_chunk_age / 2), self.writer.poll, clock=wall)
        self.create_timer(cfg.diagnostics_period, self.publish_diagnostics, clock=wall)
        self.get_logger().info(f'recording to {self.output}')
        self.discover()

    def _read_parameters(self):
        """Declare every RecorderConfig field as a parameter and build the validated config."""
        defaults = RecorderConfig()
        values = {}
        for name in RecorderConfig.__dataclass_fields__:
            default = getattr(defaults, name)
            try:
                if name == 'topics':
                    self.declare_parameter(name, Parameter.Type.STRING_ARRAY)
                    try:
                        value = list(self.get_parameter(name).value)
                    except ParameterUninitializedException:
                        value = []
                elif isinstance(default, float):  # accept 2 as well as 2.0
                    self.declare_parameter(name, default, ParameterDescriptor(dynamic_typing=True))
                    value = self.get_parameter(name).value
                    value = float(value) if isinstance(value, int) and not isinstance(value, bool) \
                        else value
                else:
                    self.declare_parameter(name, default)
                    value = self.get_parameter(name).value
            except ParameterException as exc:
                raise ConfigError(f'{name}: {exc}') from None
            values[name] = value
        return RecorderConfig(**values).validate()

    def _on_set_parameters(self, params):
        for p in params:
            if p.name in RecorderConfig.__dataclass_fields__:
                return SetParametersResult(successful=False,
                                           reason=f'{p.name}: read at start only; restart the recorder')
        return SetParametersResult(successful=True)

    def wanted(self, name):
        if self._exclude is not None and self._exclude.search(name):
            return False
        if not self._topics and self._regex is None:
            return True
        return name in self._topics or (self._regex is not None and self._regex.search(name) is not None)

    def discover(self):
        for name, types in self.get_topic_names_and_types():
            if name in self.recording or name in self._skipped or not self.wanted(name):
                continue
            publishers = self.get_publishers_info_by_topic(name)
            if not publishers:
                continue  # QoS unknown until a publisher exists; look again next pass
            type_name = types[0]
            if len(types) > 1:
                self.get_logger().warning(f'{name}: several types {types}; recording {type_name}')
            try:
                cls = message_class(type_name)
            except (ImportError, AttributeError, ValueError):
                self.get_logger().warning(f'{name}: type {type_name} is not installed here; not recorded')
                self._skipped.add(name)
                continue
            offered = [p.qos_profile for p in publishers]
            type_hash = str(publishers[0].topic_type_hash)
            try:
                self.writer.add_topic(name, type_name, [qos_dict(q) for q in offered],
                                      type_hash if type_hash.startswith('RIHS01_') else None)
            except BagError as exc:
                self.get_logger().warning(f'{name}: not recorded: {exc}')
                self._skipped.add(name)
                continue
            reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
            latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=self.config.queue_depth,
                reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
            self.recording[name] = self.create_subscription(
                cls, name, self._callback(name), qos, raw=True)
            self.get_logger().info(f'recording {name} [{type_name}] '
                                   f'({"reliable" if reliable else "best effort"}'
                                   f'{", transient local" if latched else ""})')

    def _callback(self, topic):
        write = self.writer.write
        now = time.time_ns

        def on_message(data):
            try:
                write(topic, data, now())
            except (OSError, BagError) as exc:  # e.g. disk full: count and say so, keep running
                self.write_errors += 1
                if time.monotonic() - self._last_error_log > 5.0:
                    self._last_error_log = time.monotonic()
                    self.get_logger().error(f'{topic}: write failed ({self.write_errors} so far): {exc}')
        return on_message

    def publish_diagnostics(self):
        counts = self.writer.counts
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN if self.write_errors else DiagnosticStatus.OK,
            name=f'{self.get_name()}: recorder', hardware_id=self.output,
            message=f'{self.writer.message_count} messages on {len(counts)} topics')
        status.values = [KeyValue(key=t, value=str(n)) for t, n in sorted(counts.items())] + [
            KeyValue(key='messages', value=str(self.writer.message_count)),
            KeyValue(key='chunks_written', value=str(self.writer.chunks_written)),
            KeyValue(key='bytes', value=str(self.writer.bytes_written)),
            KeyValue(key='write_errors', value=str(self.write_errors))]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    def close(self):
        """Finalize the bag and log what it holds."""
        if self.writer.closed:
            return
        self.writer.close()
        log = self.get_logger()
        counts = self.writer.counts
        log.info(f'closed {self.output}: {self.writer.message_count} messages, '
                 f'{self.writer.chunks_written} chunks, {self.write_errors} write errors')
        for topic, n in sorted(counts.items()):
            log.info(f'  {topic}: {n}')


def build_parser():
    return argparse.ArgumentParser(
        prog='recorder', formatter_class=argparse.RawDescriptionHelpFormatter,
        description=__doc__.split('\n\n')[0], epilog=PARAMS_HELP,
        usage='recorder [-h] [--ros-args -p NAME:=VALUE ...]')


def main(argv=None):
    argv = list(sys.argv if argv is None else argv)
    # --help and unknown options are handled before ROS starts. ROS arguments are left to rclpy.
    ros_start = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    build_parser().parse_args(argv[1:ros_start])

    stop = []

    def request_stop(signum, _frame):
        stop.append(signum)

    # Our handlers, not rclpy's and not KeyboardInterrupt: a signal only sets a flag, so it can never cut a
    # write in half; the loop below then drains and finalizes.
    signal.signal(signal.SIGINT, request_stop)
    signal.signal(signal.SIGTERM, request_stop)
    problem = ros_init_problem(argv)  # a missing or unparsable --params-file: one line, no traceback
    if problem:
        print(f'recorder: error: {problem}', file=sys.stderr)
        return 2
    node = None
    try:
        try:
            node = Recorder()
        except (ConfigError, BagError) as exc:
            print(f'recorder: error: {exc}', file=sys.stderr)
            return 2
        executor = make_executor()  # EventsExecutor: a fraction of the per-message cost (the recorder's limit)
        executor.add_node(node)
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        # Drain what has already arrived (bounded), then finalize.
        deadline = time.monotonic() + 2.0
        idle = 0
        while idle < 3 and time.monotonic() < deadline and rclpy.ok():
            before = node.writer.message_count
            executor.spin_once(timeout_sec=0.05)
            idle = idle + 1 if node.writer.message_count == before else 0
        node.close()
        return 0
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
