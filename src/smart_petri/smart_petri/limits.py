"""Default limits of the analyses (a module of its own so the command line reads them without numpy)."""

#: Default limit on the number of reachable markings explored.
DEFAULT_MAX_STATES = 2_000_000

#: Default time limit of a soundness check (seconds).
DEFAULT_TIME_LIMIT = 5.0
