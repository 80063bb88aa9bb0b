"""What every subcommand shares: numbers in a range, PNG plot paths, argument errors on one line."""
import argparse
import re

import pytest

from ar_tracking.cli.main import main, number, output_file, png_path


@pytest.mark.parametrize('kind, text, expected', [
    (number(), '-2.5', -2.5),
    (number(0, 1), '0', 0.0),
    (number(0, 1), '1', 1.0),
    (number(0, low_open=True), '1e-9', 1e-9),
    (number(1, integer=True), '640', 640),
])
def test_a_number_in_range_is_taken(kind, text, expected):
    assert kind(text) == expected


@pytest.mark.parametrize('kind, text, message', [
    (number(), 'nan', 'nan is not in (-inf, inf)'),
    (number(), 'inf', 'inf is not in (-inf, inf)'),
    (number(0, 1), '1.5', '1.5 is not in [0, 1]'),
    (number(0, low_open=True), '0', '0 is not in (0, inf)'),
    (number(1, integer=True), '0', '0 is not in [1, inf)'),
    (number(1, integer=True), '2.5', '2.5 is not an integer'),
    (number(), 'fast', 'fast is not a number'),
])
def test_a_number_out_of_range_says_so(kind, text, message):
    with pytest.raises(argparse.ArgumentTypeError, match=f'^{re.escape(message)}$'):
        kind(text)


@pytest.mark.parametrize('text, ok', [('plot.png', True), ('PLOT.PNG', True), ('plot.txt', False), ('plot', False),
                                      ('.', False)])
def test_a_plot_is_a_png_file(text, ok):
    if ok:
        assert png_path(text) == text
    else:
        with pytest.raises(argparse.ArgumentTypeError, match='give the name of a .png file'):
            png_path(text)


@pytest.mark.parametrize('kind, name, message', [
    (output_file, '{tmp}/no/such/folder/out.yaml', 'the folder {tmp}/no/such/folder does not exist'),
    (png_path, '{tmp}/no/such/folder/out.png', 'the folder {tmp}/no/such/folder does not exist'),
    (output_file, '{tmp}', 'is a folder; give the name of the file to write'),
])
def test_a_file_that_cannot_be_written_is_refused_with_the_options(tmp_path, kind, name, message):
    """Checked when the options are read: the commands write their files after their work."""
    with pytest.raises(argparse.ArgumentTypeError) as info:
        kind(name.format(tmp=tmp_path))
    assert message.format(tmp=tmp_path) in str(info.value)
    assert kind(str(tmp_path / 'out.png')) == str(tmp_path / 'out.png')


@pytest.mark.parametrize('argv, words', [
    (['evaluate', 'a.tum', 'b.tum', '--rpe-delta', 'nan'], '--rpe-delta'),
    (['simulate', 'x.yaml', '--out', 'o', '--storage', 'mcpa'], "invalid choice: 'mcpa'"),
    (['track-model'], 'required'),
    (['no-such-command'], "invalid choice: 'no-such-command'"),
    (['calibrate', 'dlt', 'points.csv', '--out', '/no/such/folder/cam.yaml'], 'the folder /no/such/folder does not exist'),
    (['calibrate', 'import-halcon', '--focus', '0.008', '--kappa', '0', '--sx', '8e-6', '--sy', '8e-6', '--cx', '320',
      '--cy', '240', '--width', '640', '--height', '480', '--out', '/no/such/folder/cam.yaml'], 'does not exist'),
    (['fuse-bag', 'b', '--params', 'p.yaml', '--plot', '/no/such/folder/p.png'], 'does not exist'),
])
def test_an_argument_error_is_one_line(capsys, argv, words):
    """What the README promises of every bad input: exit 2 and one line, not argparse's usage before it."""
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('ar-tracking') and ': error: ' in err and words in err, err
