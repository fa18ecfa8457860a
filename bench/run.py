"""
Run every benchmark script of ``bench/`` in turn and keep each one's output (``make bench``).

Each script prints ratios against a baseline measured in its own run (see its
docstring); this runner only runs them one after the other (never two at once:
they would load each other) and writes what each printed, verbatim, to
``docs/bench-results/<script>.txt`` under a header with the date, the git
commit (``+dirty`` when ``rimless_ros/`` or ``bench/`` has uncommitted edits)
and the 1/5/15-minute load average before and after the script.  The README's
benchmark table and docs/benchmarks.md quote these files.

After the run it copies each result file into the blocks of docs/*.md
marked ``<!-- bench-results:NAME -->`` ... ``<!-- end bench-results:NAME -->``
(a fenced block, replaced whole), so the documents show the outputs verbatim.

Usage: ``.venv/bin/python bench/run.py [--only NAME ...] [--out DIR] [--no-docs]``
(``--no-docs``: leave the documents alone; ``--docs-only``: update them from the
existing result files without running anything; NAME: a script name without
``bench_`` and ``.py``, e.g. ``core``).  The ROS scripts need ``ROS_DOMAIN_ID``
(``make bench`` picks one) and ``AMENT_PREFIX_PATH``; the soak runs 30
minutes (its slope after a 5-minute warm-up).  Exit status: 0, or 1 if a script
failed (its output is kept, with the exit status in the header).
"""

from __future__ import annotations

import argparse
import datetime
import os
import re
import subprocess
import sys
import time
from typing import Dict, List

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

SCRIPTS: Dict[str, List[str]] = {
    # name -> arguments; the order puts the quick, CPU-bound scripts first.
    'core': [],
    'cli': [],
    'cli_output': ['--runs', '3'],
    'metastability': [],
    'figures': [],
    'rerun': [],
    'discovery': [],
    'first_impact': ['--runs', '10'],
    'ros': ['--runs', '3'],
    'soak': ['--minutes', '30', '--warmup', '300', '--every', '15'],
}
"""Every benchmark script (``bench/bench_<name>.py``) and the arguments of the published run."""


def git_commit() -> str:
    """Return the short commit of the checkout, ``+dirty`` if the code or benches changed."""
    try:
        commit = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=ROOT, text=True,
                                capture_output=True, check=True).stdout.strip()
        dirty = subprocess.run(['git', 'status', '--porcelain', 'rimless_ros', 'bench'],
                               cwd=ROOT, text=True, capture_output=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return 'unknown'
    return commit + ('+dirty' if dirty else '')


def load() -> str:
    """Return the 1/5/15-minute load average as text."""
    return ' '.join(f'{x:.2f}' for x in os.getloadavg())


MARK = re.compile(r'(<!-- bench-results:(\w+) -->\n)(.*?)(<!-- end bench-results:\2 -->)',
                  re.S)


def update_docs(results: str, docs: str) -> List[str]:
    """Replace every marked block of ``docs``/*.md with its result file; return what changed."""
    changed = []
    for name in sorted(os.listdir(docs)):
        if not name.endswith('.md'):
            continue
        path = os.path.join(docs, name)
        with open(path, encoding='utf-8') as fh:
            text = fh.read()

        def block(match: 're.Match[str]') -> str:
            result = os.path.join(results, f'bench_{match.group(2)}.txt')
            if not os.path.exists(result):
                return match.group(0)  # not run yet: the block stays as it is
            with open(result, encoding='utf-8') as fh:
                body = fh.read().rstrip('\n')
            return f'{match.group(1)}```\n{body}\n```\n{match.group(4)}'
        new = MARK.sub(block, text)
        if new != text:
            with open(path, 'w', encoding='utf-8') as fh:
                fh.write(new)
            changed.append(os.path.relpath(path, ROOT))
    return changed


def main() -> int:
    """Run the scripts; return 0, or 1 if one failed."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--only', nargs='+', choices=sorted(SCRIPTS), metavar='NAME',
                        help=f'run only these ({", ".join(SCRIPTS)})')
    parser.add_argument('--out', default=os.path.join(ROOT, 'docs', 'bench-results'),
                        help='directory of the result files (docs/bench-results)')
    parser.add_argument('--no-docs', action='store_true',
                        help='do not copy the results into the marked blocks of docs/*.md')
    parser.add_argument('--docs-only', action='store_true',
                        help='only --update-docs from the existing result files')
    args = parser.parse_args()
    if args.docs_only:
        changed = update_docs(args.out, os.path.join(ROOT, 'docs'))
        print('updated: ' + (', '.join(changed) or 'nothing'))
        return 0
    names = args.only or list(SCRIPTS)
    os.makedirs(args.out, exist_ok=True)
    failed = []
    for i, name in enumerate(names, 1):
        script = os.path.join(HERE, f'bench_{name}.py')
        command = [sys.executable, script, *SCRIPTS[name]]
        shown = ' '.join(['bench/' + os.path.basename(script), *SCRIPTS[name]])
        print(f'[{i}/{len(names)}] {shown} ...', flush=True)
        before, t0 = load(), time.monotonic()
        started = datetime.datetime.now().isoformat(timespec='seconds')
        proc = subprocess.run(command, cwd=ROOT, text=True, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT)
        wall = time.monotonic() - t0
        header = (f'$ {shown}\n# {started}, commit {git_commit()}, {os.cpu_count()} cpu, '
                  f'load (1/5/15 min) before {before}, after {load()}, {wall:.0f} s, '
                  f'exit status {proc.returncode}\n\n')
        path = os.path.join(args.out, f'bench_{name}.txt')
        with open(path, 'w', encoding='utf-8') as fh:
            fh.write(header + proc.stdout)
        print(f'    exit {proc.returncode} after {wall:.0f} s -> '
              f'{os.path.relpath(path, ROOT)}', flush=True)
        if proc.returncode != 0:
            failed.append(name)
    if not args.no_docs:
        changed = update_docs(args.out, os.path.join(ROOT, 'docs'))
        print('updated: ' + (', '.join(changed) or 'nothing'))
    if failed:
        print(f'failed: {", ".join(failed)} (see their result files)', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
