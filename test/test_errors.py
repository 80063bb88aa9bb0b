"""The shared YAML reader: every file it cannot take is one line naming the file and what is wrong; and the
hint for a misspelt name."""
import pytest

from ar_tracking.errors import ArTrackingError, nearest_name, read_yaml

BAD_FILES = [
    # (what is wrong, file content, the error after "PATH: ")
    ('binary file', b'solid \xff\xfe\x00binary', 'cannot read parameter file (not a text file, so not YAML)'),
    # PyYAML's own messages span two to six lines, quoting the text with a caret under the column.
    ('mapping value in a value', 'a: 1\nb: c: d\n',
     'not valid YAML: line 2, column 5: mapping values are not allowed here'),
    ('unclosed flow sequence', 'nodes: [', "not valid YAML: line 1, column 9: expected the node content, but found "
                                           "'<stream end>'"),
    ('unclosed quote', 'a: "x\n', 'not valid YAML: line 2, column 1: found unexpected end of stream'),
    # PyYAML gives a character offset here, not a line and column.
    ('control character', 'a: 1\nb: \x07\n', 'not valid YAML: line 2, column 4: unacceptable character #x0007: '
                                             'special characters are not allowed'),
]


@pytest.mark.parametrize('what, content, message', BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_a_file_that_is_not_yaml_is_one_line(tmp_path, what, content, message):
    path = tmp_path / 'params.yaml'
    path.write_bytes(content) if isinstance(content, bytes) else path.write_text(content)
    with pytest.raises(ArTrackingError) as info:
        read_yaml(path, what='parameter file')
    assert str(info.value) == f'{path}: {message}'


@pytest.mark.parametrize('name, known, hint', [
    ('qos_dept', ['reliable', 'qos_depth'], "did you mean 'qos_depth'?"),
    ('/chater', ['/chatter', '/imu'], "did you mean '/chatter'?"),
    ('frame_rate_hz', ['qos_depth', 'reliable'], 'known: qos_depth, reliable'),
    ('anything', [], 'known: none'),
    (3, [1, 2, 'seed'], 'known: 1, 2, seed'),   # YAML keys need not be strings
])
def test_nearest_name(name, known, hint):
    assert nearest_name(name, known, 'known') == hint
