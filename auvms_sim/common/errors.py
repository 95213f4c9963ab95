"""Errors every layer may raise (no rclpy): the command line prints a UserError as one line and exits 2."""


class UserError(Exception):
    """A mistake of the user's (bad file, bad value): printed as one line, exit code 2, no traceback."""
