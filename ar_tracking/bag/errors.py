"""The one error type of bag I/O."""
from ar_tracking.errors import ArTrackingError


class BagError(ArTrackingError):
    """A bag that cannot be opened, read, verified or written; the message names the file and topic."""
