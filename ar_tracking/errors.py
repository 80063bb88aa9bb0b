"""The one error type every core raises for bad input, so nodes and the CLI can report it."""


class ArTrackingError(ValueError):
    """Bad input or configuration; the message says what is wrong and where."""


def read_yaml(path, error: type = ArTrackingError, what: str = 'file'):
    """The YAML document at ``path``; an unreadable or malformed file is one ``error`` naming it."""
    from pathlib import Path

    import yaml
    path = Path(path)
    try:
        return yaml.safe_load(path.read_text())
    except OSError as exc:
        raise error(f'{path}: cannot read {what} ({exc.strerror})') from None
    except UnicodeDecodeError:
        raise error(f'{path}: cannot read {what} (not a text file, so not YAML)') from None
    except yaml.YAMLError as exc:
        raise error(f'{path}: not valid YAML ({exc})'.replace('\n', ' ')) from None
