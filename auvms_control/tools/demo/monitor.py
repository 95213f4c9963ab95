"""The demo's live monitor: a node in this process that counts the messages of every contract topic, follows sim
time (/clock) and /diagnostics, keeps the bytes of the topics the planar series need and decodes them after the
run; it also sets the simulator's parameters (the switch to free run) and reports what it has matched."""
from __future__ import annotations

import time

from auvms_sim.common.stamps import NS
from auvms_sim.common.topics import CONTRACT, message_class

NAMESPACE = '/auvms'

# Every topic of the contract (relative to the namespace), by type.
TOPIC_TYPES = {t.name: t.type for t in CONTRACT}


class Monitor:
    """A node in this process: message counts of every contract topic, sim progress, and per-stamp records.

    It must keep up with a lockstep run that may go several times faster than real time on a loaded machine
    (else the publishers' queues overflow and it loses messages): it subscribes raw (serialized), only counts and
    keeps the bytes while the run goes, and deserializes after it (``decode``). /clock and /diagnostics, and the
    first ground-truth state (for the start-up), are read at once.

    ``records[key][stamp ns]`` after ``decode``: 'mu_true', 'mu_meas', 'error', 'dist' (2 each), 'thrusters'
    (4), 'torques' (2), 'gt_odom' (x, y, psi, u, v, r), 'gt_js' (theta 2, theta_dot 2, applied torque 2),
    'gt_thrust' (applied thrust 4).
    """

    KEEP = ('ground_truth/odom', 'ground_truth/joint_states', 'ground_truth/end_effector/pose',
            'ground_truth/thrusters', 'end_effector/pose', 'controller/tracking_error',
            'controller/disturbance_estimate', 'cmd/thrusters', 'cmd/joint_torques')

    def __init__(self, namespace: str = NAMESPACE, keep: bool = True):
        import rclpy
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.serialization import deserialize_message
        from rclpy.signals import SignalHandlerOptions

        from auvms_sim.ros.nodeutil import make_executor

        self._rclpy = rclpy
        self._deserialize = deserialize_message
        self.context = rclpy.Context()
        # No rclpy signal handlers: the demo handles Ctrl-C itself (see spin), and the context lives on
        # to drain the last messages.
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('demo_monitor', namespace=namespace, context=self.context,
                                      start_parameter_services=False)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self.counts = {t: 0 for t in TOPIC_TYPES}
        self.raw = {t: [] for t in self.KEEP}
        self.records = {k: {} for k in ('mu_true', 'mu_meas', 'error', 'dist', 'thrusters', 'torques',
                                        'gt_odom', 'gt_js', 'gt_thrust')}
        self.diagnostics = {}   # status name -> {key: value} (latest)
        self.stop_requested = False
        self.sim_time = 0.0
        self.first_state = None  # wall time of the first ground-truth state
        self.wall_first_advance = None
        self.sim_first_advance = None
        self.wall_last = None
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.types = {t: message_class(n) for t, n in TOPIC_TYPES.items()}
        live = {'/clock': self._on_clock, '/diagnostics': self._on_diagnostics}
        self.subs = {}
        for t in CONTRACT:
            topic = t.name
            if topic in live:
                cb = self._live(topic, live[topic])
            elif topic in self.KEEP and keep:
                cb = self._keeper(topic)
            else:
                cb = self._counter(topic)
            self.subs[topic] = self.node.create_subscription(self.types[topic], topic, cb,
                                                             latched if t.transient_local else reliable, raw=True)

    # --- during the run: cheap -----------------------------------------------------------------------------------
    def _counter(self, topic):
        counts = self.counts

        def cb(raw):
            counts[topic] += 1
        return cb

    def _keeper(self, topic):
        counts, keep = self.counts, self.raw[topic]

        def cb(raw):
            counts[topic] += 1
            keep.append(raw)
            if self.first_state is None and topic == 'ground_truth/odom':
                self.first_state = time.monotonic()
        return cb

    def _live(self, topic, handler):
        msg_type = self.types[topic]

        def cb(raw):
            self.counts[topic] += 1
            handler(self._deserialize(raw, msg_type))
        return cb

    def _on_clock(self, msg):
        t = msg.clock.sec + msg.clock.nanosec * 1e-9
        now = time.monotonic()
        if t > self.sim_time and self.wall_first_advance is None:
            # The first advance: the lockstep loop runs from here (start-up and discovery are not counted).
            self.wall_first_advance, self.sim_first_advance = now, self.sim_time
        self.sim_time = max(self.sim_time, t)
        self.wall_last = now

    def _on_diagnostics(self, msg):
        for st in msg.status:
            self.diagnostics[st.name] = {kv.key: kv.value for kv in st.values}

    # --- after the run --------------------------------------------------------------------------------------------
    def decode(self):
        """Deserialize what was kept into ``records`` (by stamp; a re-sent state overwrites itself)."""
        from auvms_sim.wire import conversions as cv
        R = self.records

        def ns(m):
            return m.header.stamp.sec * NS + m.header.stamp.nanosec

        def each(topic):
            for raw in self.raw[topic]:
                yield self._deserialize(raw, self.types[topic])

        for m in each('ground_truth/odom'):
            p, o, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
            R['gt_odom'][ns(m)] = (p.x, p.y, cv.quaternion_yaw(o), tw.linear.x, tw.linear.y, tw.angular.z)
        for m in each('ground_truth/joint_states'):
            R['gt_js'][ns(m)] = (*m.position[:2], *m.velocity[:2], *m.effort[:2])
        for m in each('ground_truth/thrusters'):
            try:
                R['gt_thrust'][ns(m)] = tuple(cv.parse_command(m, cv.THRUSTER_NAMES, 'ground_truth/thrusters')[1])
            except cv.MessageError:
                continue
        for topic, key in (('ground_truth/end_effector/pose', 'mu_true'), ('end_effector/pose', 'mu_meas')):
            for m in each(topic):
                R[key][ns(m)] = (m.pose.position.x, m.pose.position.y)
        # The controller's outputs: the first answer of a stamp counts (a re-sent state gets the same answer; the
        # zero output after its state timeout, at the end, repeats the last stamp and must not replace it).
        for topic, key in (('controller/tracking_error', 'error'), ('controller/disturbance_estimate', 'dist')):
            for m in each(topic):
                R[key].setdefault(ns(m), (m.vector.x, m.vector.y))
        for topic, key, names in (('cmd/thrusters', 'thrusters', cv.THRUSTER_NAMES),
                                  ('cmd/joint_torques', 'torques', cv.JOINT_NAMES)):
            for m in each(topic):
                try:
                    stamp, values = cv.parse_command(m, names, topic)
                except cv.MessageError:
                    continue
                R[key].setdefault(stamp, tuple(values))
        self.raw = {t: [] for t in self.KEEP}
        return R

    def set_parameters(self, node: str, timeout: float = 30.0, **values) -> str | None:
        """Set parameters of node ``node`` (in the namespace); None when accepted, else the reason."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        cli = self.node.create_client(SetParameters, self._full(f'{node}/set_parameters'))
        try:
            if not cli.wait_for_service(timeout_sec=timeout):
                return f'{node} offers no parameter service'
            req = SetParameters.Request()
            req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
            fut = cli.call_async(req)
            end = time.monotonic() + timeout
            while not fut.done() and time.monotonic() < end:
                self.spin(0.05)
            if not fut.done():
                return f'{node} did not answer'
            bad = [r.reason for r in fut.result().results if not r.successful]
            return '; '.join(bad) or None
        finally:
            self.node.destroy_client(cli)

    def unmatched(self, nodes) -> set:
        """The topics of ``nodes`` (their publisher in the contract) this monitor has no matched publisher of."""
        self.spin(0.0)
        return {t.name for t in CONTRACT if t.publisher in nodes and self.subs[t.name].get_publisher_count() == 0}

    def subscribers(self, topic: str) -> int:
        """Readers of ``topic`` (relative to the namespace) in the graph, this monitor's own included."""
        return self.node.count_subscribers(self._full(topic))

    def publishers(self, topic: str) -> int:
        return self.node.count_publishers(self._full(topic))

    def _full(self, topic: str) -> str:
        return topic if topic.startswith('/') else f'{self.node.get_namespace().rstrip("/")}/{topic}'

    def spin(self, budget: float = 0.05):
        """Handle what has arrived, for about ``budget`` wall seconds. A stop request (``stop_requested``, set by
        the demo's SIGINT/SIGTERM handler) becomes a KeyboardInterrupt here, in plain Python, never inside an
        executor callback."""
        end = time.monotonic() + budget
        while time.monotonic() < end and self.context.ok():
            if self.stop_requested:
                raise KeyboardInterrupt
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, end - time.monotonic())))

    def real_time_factor(self) -> float | None:
        if self.wall_first_advance is None or self.wall_last is None:
            return None
        wall = self.wall_last - self.wall_first_advance
        return (self.sim_time - self.sim_first_advance) / wall if wall > 0 else None

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)
