"""Time on the wire: integer nanoseconds (one constant, used wherever a stamp is built or taken apart)."""

NS = 1_000_000_000  # nanoseconds per second: builtin_interfaces/Time is (sec, nanosec), bags store ns
