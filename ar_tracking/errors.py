"""The one error type every core raises for bad input, so nodes and the CLI can report it."""


class ArTrackingError(ValueError):
    """Bad input or configuration; the message says what is wrong and where."""
