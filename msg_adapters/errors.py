from ar_tracking.errors import ArTrackingError


class MessageError(ArTrackingError):
    """A message whose fields cannot be converted; the text names the type and the field."""
