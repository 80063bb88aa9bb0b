import functools

from ar_tracking.errors import ArTrackingError


class MessageError(ArTrackingError):
    """A message whose fields cannot be converted; the text names the type and the field."""


def reads(typename: str):
    """Decorate a reader so that a message of the wrong kind (a missing field) is a MessageError
    naming what was expected, not an AttributeError from deep inside."""
    def decorate(reader):
        @functools.wraps(reader)
        def checked(msg, *args, **kwargs):
            try:
                return reader(msg, *args, **kwargs)
            except AttributeError as exc:
                from msg_adapters.factory import typename_of
                raise MessageError(f'{reader.__name__} needs a {typename}, got a {typename_of(msg)} '
                                   f'without field {exc.name!r}') from None
        return checked
    return decorate
