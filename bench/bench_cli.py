"""
Benchmark the start-up of the ``rimless`` command against importing numpy + scipy.special.

The subcommands are imported lazily (rimless_ros.cli.main), so ``rimless
--help`` loads no subcommand module and ``rimless theory --json`` only the
closed forms (numpy, scipy.special).  Each command is run ``--runs`` times
(interleaved, so load changes hit all alike) as a fresh process; the table
gives min and median wall time and the ratio of the minima to the baseline
``python -c "import numpy, scipy.special"`` measured in the same run (issue
9 asks <= 1.3x).  Usage: ``.venv/bin/python bench/bench_cli.py [--runs N]``.

Byte code: numpy and scipy were compiled to ``.pyc`` when pip installed them,
and an installed ``rimless_ros`` is too.  The editable install of a checkout
compiles its modules at the first import, unless ``PYTHONDONTWRITEBYTECODE``
is set (it is on some CI machines): then every start would compile them
from source again (~40 ms here).  So the script byte-compiles the package
first (``compileall``) and says so: both sides start from byte code.
"""

import argparse
import compileall
import os
import statistics
import subprocess
import sys
import time

BASELINE = 'python -c "import numpy, scipy.special"'


def commands() -> dict:
    """Return label -> argv of the commands to time (the baseline first)."""
    rimless = os.path.join(os.path.dirname(sys.executable), 'rimless')
    cli = ([rimless] if os.path.exists(rimless)
           else [sys.executable, '-m', 'rimless_ros.cli.main'])
    return {
        BASELINE: [sys.executable, '-c', 'import numpy, scipy.special'],
        'rimless --help': cli + ['--help'],
        'rimless theory --json': cli + ['theory', '--alpha', '0.5', '--phi', '0.1', '--json'],
    }


def main() -> None:
    """Time every command and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--runs', type=int, default=5, help='runs per command (5)')
    args = parser.parse_args()
    cmds = commands()
    package = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                           'rimless_ros')
    compiled = compileall.compile_dir(package, quiet=1)
    times = {label: [] for label in cmds}
    load = os.getloadavg()
    for _ in range(max(3, args.runs)):
        for label, argv in cmds.items():
            start = time.perf_counter()
            subprocess.run(argv, stdout=subprocess.DEVNULL, check=True)
            times[label].append(time.perf_counter() - start)
    base = min(times[BASELINE])
    print(f'load average (1, 5, 15 min) at start: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; '
          f'{os.cpu_count()} cores; {max(3, args.runs)} runs each; rimless_ros byte-compiled '
          f'first ({"ok" if compiled else "FAILED"}; PYTHONDONTWRITEBYTECODE='
          f'{os.environ.get("PYTHONDONTWRITEBYTECODE", "")!r})\n')
    print('| command | min [ms] | median [ms] | min / baseline min |')
    print('|---|---:|---:|---:|')
    for label, values in times.items():
        print(f'| `{label}` | {1e3 * min(values):.0f} | {1e3 * statistics.median(values):.0f} '
              f'| {min(values) / base:.2f}x |')


if __name__ == '__main__':
    main()
