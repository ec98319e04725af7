"""The one exception type a user can cause; the CLI prints its message and exits 2."""


class NeuroplannerError(Exception):
    """Bad input: the message says what was wrong and what to do."""
