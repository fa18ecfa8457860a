"""
``rimless figures --out DIR`` / ``--png DIR`` on a full disk: exit 1, one line, no truncated file.

* A real full disk: ``--out`` on a small tmpfs mounted in a private mount
  namespace of the command (``unshare -m``; root only, skipped with the reason
  otherwise), so the worker processes that write the figures see it too.
  Every file left in DIR is complete (checked by its format) or the previous
  one, byte for byte; no partial ``.part`` file is left.
* In-process, with ENOSPC injected after N bytes (as test_sweep_output.py does):
  the data and image writers keep the previous file; a screenshot that cannot be
  copied into ``--png DIR``, or that is not a complete PNG, is exit 1 and the
  previous PNG stays.
"""

import errno
import io
import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from rimless_ros.cli import main as cli

TMPFS_SIZE = '1m'
"""Size of the full disk: a few of the ~80 files (6 MB in all) fit, then ENOSPC."""
OLD = b'the previous file'
FULL = os.strerror(errno.ENOSPC)


def _parts(directory):
    return [p for p in os.listdir(directory) if p.endswith('.part')]


def _complete(path):
    """Assert the figure output ``path`` is a complete file of its format."""
    with open(path, 'rb') as f:
        data = f.read()
    if path.endswith('.pdf'):
        assert data.startswith(b'%PDF') and data.rstrip().endswith(b'%%EOF'), path
    elif path.endswith('.png'):
        assert data.startswith(b'\x89PNG') and data.endswith(b'IEND\xaeB`\x82'), path
    elif path.endswith('.svg'):
        assert data.rstrip().endswith(b'</svg>'), path
    elif path.endswith('.csv'):
        header = data.splitlines()[0].decode()
        table = np.loadtxt(path, delimiter=',', ndmin=2)
        assert table.shape[1] == header.count(',') + 1, path
    elif path.endswith('.npz'):
        with np.load(path) as npz:
            for key in npz.files:
                npz[key]  # decompresses (a truncated member raises)
    else:
        raise AssertionError(f'unexpected output {path}')


def _unshare_mount_permitted():
    if shutil.which('unshare') is None:
        return 'no unshare(1)'
    probe = subprocess.run(['unshare', '-m', '--propagation', 'private', 'sh', '-c',
                            'mount -t tmpfs -o size=16k tmpfs /mnt'], capture_output=True,
                           text=True)
    return None if probe.returncode == 0 else ('cannot mount a tmpfs in a private mount '
                                               f'namespace: {probe.stderr.strip()}')


def test_figures_out_on_a_full_tmpfs_is_exit_1_and_leaves_no_truncated_file(tmp_path):
    reason = _unshare_mount_permitted()
    if reason:
        pytest.skip(reason)
    out = tmp_path / 'figs'
    out.mkdir()
    # The previous files of one figure that fits and one that does not (a 0.9 MB npz).
    old_names = ('fig1_schematic.pdf', 'period_difference_map_grid.npz')
    # Mount the tmpfs over DIR inside the namespace, put the previous files there, run.
    script = ('mount -t tmpfs -o size="$1" tmpfs "$2" && for n in $3; do printf %s "$4" '
              '> "$2/$n"; done && "$5" -m rimless_ros.cli.main figures --out "$2"; rc=$?; '
              'mkdir -p "$6" && cp -a "$2"/. "$6"/ && exit $rc')
    keep = tmp_path / 'kept'
    proc = subprocess.run(['unshare', '-m', '--propagation', 'private', 'sh', '-c', script,
                           'sh', TMPFS_SIZE, str(out), ' '.join(old_names), OLD.decode(),
                           sys.executable, str(keep)],
                          capture_output=True, text=True, timeout=600,
                          stdin=subprocess.DEVNULL)
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    failed = re.fullmatch(rf"rimless figures: error: cannot write '(.+)': {FULL}", lines[0])
    assert failed, lines[0]
    left = sorted(os.listdir(keep))
    assert not _parts(keep), left
    failed_name = os.path.basename(failed.group(1))
    for name in left:
        data = (keep / name).read_bytes()
        if name in old_names and data == OLD:
            continue  # the previous file, as it was
        assert name != failed_name, f'{name}: the file that failed is there and not the old'
        _complete(str(keep / name))
    for name in old_names:
        assert name in left  # replaced by a complete one (checked above) or kept
    assert 'period_difference_map_grid.npz' in left
    # What was reported as written is there, complete.
    for line in proc.stdout.splitlines():
        if line.startswith('wrote '):
            for name in line.split(': ', 1)[1].split(', '):
                assert name in left, (name, left)


@pytest.mark.parametrize('fmt', ['pdf', 'svg', 'png', 'csv', 'npz'])
def test_each_figure_writer_keeps_the_previous_file_on_a_full_disk(tmp_path, full_disk, fmt):
    from rimless_ros.figures import figure_units as fu
    from rimless_ros.figures.figure_style import pyplot
    plt = pyplot()
    target = tmp_path / f'fig.{fmt}' if fmt not in ('csv', 'npz') else tmp_path / f'fig_x.{fmt}'
    target.write_bytes(OLD)
    full_disk.room = 100
    with pytest.raises(OSError) as info:
        if fmt == 'csv':
            fu.write_data(str(tmp_path), 'fig', {'x': {'theta': np.linspace(0, 1, 500)}})
        elif fmt == 'npz':
            fu.write_data(str(tmp_path), 'fig', {'x': {'theta': np.zeros((40, 40))}})
        else:
            fig = plt.figure()
            fig.gca().plot(np.linspace(0, 1, 50))
            fu.save_figure(plt, fig, str(tmp_path), 'fig', (fmt,), 100)
    assert info.value.filename == str(target) and info.value.errno == errno.ENOSPC
    assert fu.write_failure(info.value) == f'cannot write {str(target)!r}: {FULL}'
    assert target.read_bytes() == OLD and not _parts(tmp_path)
    full_disk.room = 10 ** 9  # room again: the same call writes a complete file
    if fmt in ('csv', 'npz'):
        fu.write_data(str(tmp_path), 'fig', {'x': {'theta': np.linspace(0, 1, 500)}
                                             if fmt == 'csv' else {'theta': np.zeros((4, 4))}})
    else:
        fig = plt.figure()
        fu.save_figure(plt, fig, str(tmp_path), 'fig', (fmt,), 100)
    _complete(str(target))


def _fake_recording(monkeypatch, shot_bytes):
    """Replace the Rerun recording and the headless viewer: each screenshot is ``shot_bytes``."""
    from rimless_ros.rerun_views import paper_recording, rerun_io
    monkeypatch.setattr(paper_recording, 'check_unshare', lambda: None)
    monkeypatch.setattr(paper_recording, 'write_recording', lambda path, *a: open(
        path, 'wb').close())

    def screenshot_tab(rrd, blueprint, application_id, png, size='1600x1000'):
        with open(png, 'wb') as f:
            f.write(shot_bytes)
    monkeypatch.setattr(rerun_io, 'screenshot_tab', screenshot_tab)
    return paper_recording.FIGURES


def _png_bytes():
    from rimless_ros.figures.figure_style import pyplot
    plt = pyplot()
    fig = plt.figure(figsize=(1, 1))
    buf = io.BytesIO()
    fig.savefig(buf, format='png', dpi=50)
    plt.close(fig)
    return buf.getvalue()


@pytest.mark.parametrize('case', ['full disk', 'truncated screenshot'])
def test_figures_png_keeps_the_previous_png(tmp_path, capsys, monkeypatch, full_disk, case):
    png = _png_bytes()
    names = _fake_recording(monkeypatch, png if case == 'full disk' else png[:-20])
    shots = tmp_path / 'shots'
    shots.mkdir()
    first = shots / f'{names[0]}.png'
    first.write_bytes(OLD)
    full_disk.room = 100 if case == 'full disk' else 10 ** 9
    status = cli.main(['figures', '--rrd', str(tmp_path / 'paper.rrd'), '--png', str(shots),
                       '--grid', '4', '--steps', '2'])
    err = capsys.readouterr().err
    assert status == 1, err
    expected = (f'cannot write {str(first)!r}: {FULL}' if case == 'full disk' else
                'is not a complete PNG file')
    assert len(err.strip().splitlines()) == 1 and expected in err, err
    assert first.read_bytes() == OLD and not _parts(shots)
    assert sorted(os.listdir(shots)) == [first.name]  # the first one failed: nothing else
