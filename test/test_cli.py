"""The offline tools end to end: totp_retime and totp_plot as subprocesses on config/panda.yaml.

Path files are written by the tests, joint columns shuffled; outputs are parsed back and checked
against the waypoints and the reported durations. Path file errors are also checked in-process
(read_path_file), where each case costs no interpreter start.
"""
import csv
import re
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from polyline import polyline_distance
from totp_ros.cli import PathFileError, plot_parser, read_path_file, retime_parser
from totp_ros.executables import executable

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / 'config' / 'panda.yaml'
JOINTS = [f'panda_joint{i}' for i in range(1, 8)]
# Waypoints in the retimer's (URDF) joint order, well inside the Panda's position limits.
WAYPOINTS = np.array([[0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.8],
                      [0.8, 0.2, -0.4, -1.5, 0.5, 2.0, 0.0],
                      [1.5, -0.2, 0.3, -2.2, -0.4, 1.2, 1.0],
                      [0.5, 0.4, 0.0, -1.0, 0.2, 2.5, -0.5]])
SHUFFLED = [3, 0, 6, 1, 5, 2, 4]  # file column k holds joint SHUFFLED[k]


def run(tool, *args, cwd=None):
    return subprocess.run([str(executable(tool)), *map(str, args)], capture_output=True, text=True,
                          timeout=120, cwd=cwd)


def write_yaml_path(path, waypoints=WAYPOINTS):
    names = [JOINTS[j] for j in SHUFFLED]
    rows = [[float(p[j]) for j in SHUFFLED] for p in waypoints]
    path.write_text(yaml.safe_dump({'joint_names': names, 'points': rows}))
    return path


def write_csv_path(path, waypoints=WAYPOINTS):
    lines = ['# a Panda path, columns in any order', ','.join(JOINTS[j] for j in SHUFFLED)]
    lines += [','.join(repr(float(p[j])) for j in SHUFFLED) for p in waypoints]
    path.write_text('\n'.join(lines) + '\n')
    return path


def reported_durations(stdout):
    """{path file name: duration in s} from totp_retime's / totp_plot's summary lines."""
    return {Path(m[0]).name: float(m[1])
            for m in re.findall(r'^(\S+): duration ([0-9.]+) s', stdout, re.M)}


def check_timed(t, q, duration, waypoints):
    assert np.all(np.diff(t) > 0), 'times must increase strictly'
    assert t[0] == 0.0
    assert t[-1] == duration
    np.testing.assert_allclose(q[0], waypoints[0], atol=1e-9)
    np.testing.assert_allclose(q[-1], waypoints[-1], atol=1e-9)


def read_timed_yaml(path):
    document = yaml.safe_load(path.read_text())
    assert document['joint_names'] == JOINTS
    points = document['points']
    t = np.array([p['time_from_start'] for p in points])
    fields = {key: np.array([p[key] for p in points])
              for key in ('positions', 'velocities', 'accelerations', 'effort')}
    for values in fields.values():
        assert values.shape == (len(t), len(JOINTS)) and np.all(np.isfinite(values))
    return document, t, fields


def read_timed_csv(path):
    with path.open() as handle:
        rows = list(csv.reader(handle))
    header, table = rows[0], np.array(rows[1:], dtype=float)
    assert header[0] == 'time'
    assert header[1:8] == [f'{j}/position' for j in JOINTS]
    assert len(header) == 1 + 4 * len(JOINTS) and table.shape[1] == len(header)
    return table[:, 0], table[:, 1:8]


# ----------------------------------------------------------------------------------------------
# totp_retime


def test_retime_many_files_writes_yaml_and_csv_that_parse_back(tmp_path):
    paths = [write_yaml_path(tmp_path / 'one.yaml'), write_csv_path(tmp_path / 'two.csv'),
             write_yaml_path(tmp_path / 'three.yml', WAYPOINTS[:2])]
    out = tmp_path / 'out'
    done = run('totp_retime', '-p', PARAMS, '-o', out, *paths)
    assert done.returncode == 0, done.stderr
    durations = reported_durations(done.stdout)
    assert set(durations) == {'one.yaml', 'two.csv', 'three.yml'}
    # progress for many files: one line per file (stderr is not a terminal), then a summary
    assert '1/3 retiming' in done.stderr and '2/3 retiming' in done.stderr
    assert '3/3 done' in done.stderr and '3 retimed, 0 failed' in done.stderr

    for name, stem, waypoints in (('one.yaml', 'one', WAYPOINTS), ('two.csv', 'two', WAYPOINTS),
                                  ('three.yml', 'three', WAYPOINTS[:2])):
        document, t, fields = read_timed_yaml(out / f'{stem}.timed.yaml')
        check_timed(t, fields['positions'], document['duration'], waypoints)
        assert document['duration'] == pytest.approx(durations[name], abs=1e-6)
        assert document['solve_time'] > 0
        assert np.max(np.diff(t)) <= 0.01 + 1e-12  # the params file's sample_period
        csv_t, csv_q = read_timed_csv(out / f'{stem}.timed.csv')
        check_timed(csv_t, csv_q, document['duration'], waypoints)
        np.testing.assert_array_equal(csv_t, t)  # both formats write the same samples exactly
        np.testing.assert_array_equal(csv_q, fields['positions'])
    # one.yaml and two.csv are the same path in two formats
    assert durations['one.yaml'] == durations['two.csv']


def test_retime_no_effort_leaves_efforts_out_of_both_formats(tmp_path):
    path = write_yaml_path(tmp_path / 'p.yaml')
    done = run('totp_retime', '-p', PARAMS, path, '--no-effort', '-q')
    assert done.returncode == 0, done.stderr
    document = yaml.safe_load((tmp_path / 'p.timed.yaml').read_text())
    assert document['points'] and all('effort' not in p for p in document['points'])
    assert all({'positions', 'velocities', 'accelerations'} <= set(p) for p in document['points'])
    header = (tmp_path / 'p.timed.csv').read_text().splitlines()[0]
    assert 'panda_joint1/acceleration' in header and 'effort' not in header


def test_retime_options_scaling_sample_period_format(tmp_path):
    path = write_yaml_path(tmp_path / 'p.yaml')
    fast = run('totp_retime', '-p', PARAMS, path, '--format', 'csv')
    slow = run('totp_retime', '-p', PARAMS, path, '--format', 'yaml', '--sample-period', '0',
               '--velocity-scaling', '0.5', '--acceleration-scaling', '0.5', '-o',
               tmp_path / 'slow', '--path-interpolation', 'spline')
    assert fast.returncode == 0 and slow.returncode == 0, fast.stderr + slow.stderr
    assert fast.stderr == ''  # one file: no progress line
    # default output folder: beside the path file; --format picks the files
    assert (tmp_path / 'p.timed.csv').exists() and not (tmp_path / 'p.timed.yaml').exists()
    assert sorted(p.name for p in (tmp_path / 'slow').iterdir()) == ['p.timed.yaml']
    document, t, fields = read_timed_yaml(tmp_path / 'slow' / 'p.timed.yaml')
    check_timed(t, fields['positions'], document['duration'], WAYPOINTS)
    for waypoint in WAYPOINTS:  # sample period 0: a sample at every waypoint (and more)
        assert np.abs(fields['positions'] - waypoint).max(axis=1).min() < 1e-5  # ramp offsets
    assert document['duration'] > 1.3 * reported_durations(fast.stdout)['p.yaml']


def test_retime_path_interpolation_and_max_deviation_options(tmp_path):
    path = write_yaml_path(tmp_path / 'p.yaml')
    durations, deviations = {}, {}
    for name, options in (('blend', []), ('tight', ['--max-deviation', '0.01']),
                          ('spline', ['--path-interpolation', 'spline'])):
        done = run('totp_retime', '-p', PARAMS, path, '-f', 'yaml', '-o', tmp_path / name,
                   '--sample-period', '0.001', *options)
        assert done.returncode == 0, done.stderr
        document, t, fields = read_timed_yaml(tmp_path / name / 'p.timed.yaml')
        check_timed(t, fields['positions'], document['duration'], WAYPOINTS)
        durations[name] = document['duration']
        deviations[name] = polyline_distance(np.array(fields['positions']), WAYPOINTS).max()
    assert deviations['blend'] <= 0.1 * 1.001 and deviations['tight'] <= 0.01 * 1.001
    assert deviations['spline'] > 0.1  # the spline through these 4 waypoints bulges
    assert durations['tight'] > durations['blend']  # tighter corners: slower


def test_retime_bad_files_each_get_one_message_and_the_good_one_is_still_done(tmp_path):
    good = write_csv_path(tmp_path / 'good.csv')
    missing = tmp_path / 'missing_key.yaml'
    missing.write_text('joint_names: [%s]\n' % ', '.join(JOINTS))
    text = write_csv_path(tmp_path / 'text.csv').read_text().splitlines()
    fields = text[3].split(',')
    fields[2] = 'abc'  # line 4 (after a comment and the header), column 2: panda_joint7
    text[3] = ','.join(fields)
    (tmp_path / 'text.csv').write_text('\n'.join(text) + '\n')
    unknown = tmp_path / 'unknown.yaml'
    unknown.write_text(write_yaml_path(unknown).read_text().replace('panda_joint5', 'elbow'))
    far = WAYPOINTS.copy()
    far[1, 3] = 0.5  # panda_joint4 has an upper position limit of -0.07 rad
    beyond = write_yaml_path(tmp_path / 'beyond.yaml', far)
    done = run('totp_retime', '-p', PARAMS, '-o', tmp_path / 'out', good, missing,
               tmp_path / 'text.csv', unknown, beyond)
    assert done.returncode == 1
    assert 'Traceback' not in done.stderr
    errors = [line for line in done.stderr.splitlines() if 'error:' in line]
    assert len(errors) == 4, done.stderr
    assert f'totp_retime: error: {missing}: missing key points' in errors[0]
    assert f'{tmp_path / "text.csv"}: line 4, joint panda_joint7: \'abc\' is not a finite ' \
           'number' in errors[1]
    assert f'{unknown}: joint_names: unknown joint elbow' in errors[2]
    assert f'{beyond}: waypoint 1, joint panda_joint4' in errors[3]
    assert '4 failed' in done.stderr
    assert (tmp_path / 'out' / 'good.timed.yaml').exists()
    assert not (tmp_path / 'out' / 'text.timed.yaml').exists()


@pytest.mark.parametrize('args, complaint', [
    (['--velocity-scaling', '1.5'], 'argument --velocity-scaling: the value must be in (0.0, 1.0]'),
    (['--sample-period', 'fast'], "argument --sample-period: not a number: 'fast'"),
    (['--format', 'xml'], "argument -f/--format: invalid choice: 'xml'"),
    (['--no-such-option'], 'unrecognized arguments: --no-such-option'),
    (['--path-interpolation', 'circle'], "argument --path-interpolation: invalid choice: "
                                         "'circle'"),
    (['--max-deviation', '0'], 'argument --max-deviation: the value must be in (0.0, 10.0]'),
])
def test_retime_bad_options_are_usage_errors(tmp_path, args, complaint):
    done = run('totp_retime', '-p', PARAMS, write_yaml_path(tmp_path / 'p.yaml'), *args)
    assert done.returncode == 2
    assert done.stderr.startswith('usage: totp_retime')
    assert complaint in done.stderr
    assert not (tmp_path / 'p.timed.yaml').exists()


def test_retime_needs_params_and_names_a_bad_params_file(tmp_path):
    path = write_yaml_path(tmp_path / 'p.yaml')
    done = run('totp_retime', path)
    assert done.returncode == 2 and 'the following arguments are required: -p/--params' \
        in done.stderr
    done = run('totp_retime', '-p', tmp_path / 'nope.yaml', path)
    assert done.returncode == 1 and 'Traceback' not in done.stderr
    assert f'totp_retime: error: {tmp_path / "nope.yaml"}: cannot read the params file' \
        in done.stderr


def test_retime_refuses_two_files_writing_the_same_output(tmp_path):
    (tmp_path / 'a').mkdir()
    one = write_yaml_path(tmp_path / 'a' / 'p.yaml')
    two = write_csv_path(tmp_path / 'p.csv')
    done = run('totp_retime', '-p', PARAMS, '-o', tmp_path / 'out', one, two)
    assert done.returncode == 2 and 'would both write' in done.stderr


@pytest.mark.parametrize('parser', [retime_parser, plot_parser])
def test_help_explains_every_option(parser):
    parser = parser()
    for action in parser._actions:
        assert action.help, f'{action.option_strings or action.dest} has no help'
    text = parser.format_help()
    for action in parser._actions:
        for option in action.option_strings:
            assert option in text
    assert 'joint_names' in text and 'exit status' in text


# ----------------------------------------------------------------------------------------------
# totp_plot


def png_size(path):
    """(width, height) from a PNG's signature and IHDR chunk; fails for anything else."""
    data = path.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n', 'not a PNG'
    assert data[12:16] == b'IHDR'
    return struct.unpack('>II', data[16:24])


def test_plot_writes_a_png_of_sensible_size(tmp_path):
    path = write_csv_path(tmp_path / 'pick.csv')
    done = run('totp_plot', '-p', PARAMS, path, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    png = tmp_path / 'pick.png'  # default: the path file's name, in the current folder
    assert png_size(png) == (1500, 800)
    assert 30_000 < png.stat().st_size < 2_000_000
    import matplotlib.image
    pixels = matplotlib.image.imread(png)
    assert pixels.shape[:2] == (800, 1500)
    assert pixels[..., :3].std() > 0.05  # drawn on, not a blank canvas
    assert 'pick.csv: duration' in done.stdout and 'pick.png' in done.stdout


def test_plot_with_options_and_errors(tmp_path):
    path = write_yaml_path(tmp_path / 'p.yaml')
    out = tmp_path / 'pictures' / 'slow.png'
    done = run('totp_plot', '-p', PARAMS, path, '-o', out, '--dpi', '50', '--robot-name',
               'Panda', '--effort-scaling', '0.5')
    assert done.returncode == 0, done.stderr
    assert png_size(out) == (750, 400)
    for options in (['--path-interpolation', 'spline'], ['--max-deviation', '0.02']):
        done = run('totp_plot', '-p', PARAMS, path, '-o', tmp_path / 'other.png', *options)
        assert done.returncode == 0, done.stderr

    bad = tmp_path / 'bad.yaml'
    bad.write_text(f'joint_names: [{", ".join(JOINTS)}]\npoints:\n  - [0, 0, 0, -1, 0, 1, 0]\n'
                   '  - [0, 0, 0, -1, 0, 1, zero]\n')
    done = run('totp_plot', '-p', PARAMS, bad, '-o', tmp_path / 'bad.png')
    assert done.returncode == 1 and 'Traceback' not in done.stderr
    assert done.stderr.strip() == (f"totp_plot: error: {bad}: line 4: points[1], joint "
                                   "panda_joint7: 'zero' is not a finite number")
    assert not (tmp_path / 'bad.png').exists()

    done = run('totp_plot', '-p', PARAMS, path, '-o', tmp_path / 'x.jpg')
    assert done.returncode == 2 and '--output must name a .png file' in done.stderr
    done = run('totp_plot', '-p', PARAMS, path, '--dpi', 'many')
    assert done.returncode == 2 and "argument --dpi: not a whole number: 'many'" in done.stderr


# ----------------------------------------------------------------------------------------------
# path files, in-process


def test_read_path_file_maps_joint_names_to_the_retimer_order(tmp_path):
    for path in (write_yaml_path(tmp_path / 'p.yaml'), write_csv_path(tmp_path / 'p.csv')):
        np.testing.assert_array_equal(read_path_file(path, JOINTS), WAYPOINTS)


HEADER = ', '.join(JOINTS)


@pytest.mark.parametrize('name, text, message', [
    ('a.yaml', f'joint_names: [{HEADER}]\n', 'missing key points'),
    ('a.yaml', 'points: [[1, 2]]\n', 'missing key joint_names'),
    ('a.yaml', f'joint_names: [{HEADER}]\npoint: []\n', "line 2: unknown key 'point'"),
    ('a.yaml', f'joint_names: [{HEADER}]\npoints:\n  - [0, 0, 0, -1, 0, 1, 0]\n'
               '  - [0, 0, 0, -1, 0, 1]\n', 'line 4: points[1] has 6 values, expected 7'),
    ('a.yaml', f'joint_names: [{HEADER}]\npoints:\n  - [0, 0, 0, -1, 0, 1, 0]\n'
               '  - [0, 0, .nan, -1, 0, 1, 0]\n',
     'line 4: points[1], joint panda_joint3: nan is not a finite number'),
    ('a.yaml', f'joint_names: [{HEADER}]\npoints:\n  - [0, 0, 0, -1, 0, 1, true]\n',
     'line 3: points[0], joint panda_joint7: True is not a finite number'),
    ('a.yaml', 'joint_names: [a, b\npoints: []\n', 'not valid YAML'),
    ('a.yaml', '- 1\n- 2\n', 'expected a mapping with keys joint_names and points'),
    ('a.yaml', f'joint_names: [{HEADER}, panda_joint1]\npoints: []\n',
     'joint_names: joint panda_joint1 is named twice'),
    ('a.yaml', f'joint_names: [{HEADER.replace(", panda_joint7", "")}]\npoints: []\n',
     'joint_names: joint_names is missing panda_joint7'),
    ('a.csv', f'{HEADER.replace(" ", "")},gripper\n', 'joint_names: unknown joint gripper'),
    ('a.csv', f'{HEADER.replace(" ", "")}\n0,0,0,-1,0,1,0\n\n0,0,0,-1,0,1\n',
     'line 4: 6 values, expected 7'),
    ('a.csv', f'{HEADER.replace(" ", "")}\n0,0,0,-1,0,1,0\n0,0,0,-1,x,1,0\n',
     "line 3, joint panda_joint5: 'x' is not a finite number"),
    ('a.csv', '# nothing\n', 'empty: expected a header row of joint names'),
    ('a.txt', 'anything', "unknown path file type '.txt'"),
])
def test_read_path_file_errors_name_the_file_and_the_line_or_key(tmp_path, name, text, message):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(PathFileError) as error:
        read_path_file(path, JOINTS)
    assert str(error.value).startswith(f'{path}: ')
    assert message in str(error.value)
