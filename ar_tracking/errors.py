"""The one error type every core raises for bad input, so nodes and the CLI can report it."""


class ArTrackingError(ValueError):
    """Bad input or configuration; the message says what is wrong and where."""


def nearest_name(name, known, listing: str) -> str:
    """The hint for a ``name`` that is none of ``known`` (a misspelt key, parameter or topic): "did you mean
    'x'?" for the nearest known name, else ``listing`` followed by every known name."""
    import difflib
    names = sorted(map(str, known))
    close = difflib.get_close_matches(str(name), names, n=1)
    return f'did you mean {close[0]!r}?' if close else f'{listing}: {", ".join(names) or "none"}'


def read_yaml(path, error: type = ArTrackingError, what: str = 'file'):
    """The YAML document at ``path``; an unreadable or malformed file is one ``error`` naming it."""
    from pathlib import Path
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise error(f'{path}: cannot read {what} ({exc.strerror})') from None
    except UnicodeDecodeError:
        raise error(f'{path}: cannot read {what} (not a text file, so not YAML)') from None
    return parse_yaml(text, path, error)


def parse_yaml(text: str, source, error: type = ArTrackingError):
    """The YAML document in ``text`` (read from ``source``); malformed YAML is one ``error`` line.

    The line says where and what (``source: not valid YAML: line 3, column 5: mapping values are not
    allowed here``): PyYAML's own message spans several lines, quoting the text with a caret under it.
    """
    import yaml
    try:
        return yaml.safe_load(text)
    except yaml.reader.ReaderError as exc:
        # A character YAML refuses: PyYAML gives its offset in the text, not a line and column.
        line = text.count('\n', 0, exc.position) + 1
        column = exc.position - text.rfind('\n', 0, exc.position)
        problem = str(exc).splitlines()[0]
    except yaml.MarkedYAMLError as exc:
        line, column, problem = exc.problem_mark.line + 1, exc.problem_mark.column + 1, exc.problem
    raise error(f'{source}: not valid YAML: line {line}, column {column}: {problem}') from None
