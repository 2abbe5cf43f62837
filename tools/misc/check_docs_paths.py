# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""List every ``docs/...`` path cited in the repository that does not exist.

Scans README.md and the files under demo/, docs/, projects/, configs/, tools/ and tests/ (text
files of the suffixes below) for ``docs/<path>`` citations (a ``#anchor`` is dropped; a
citation inside a URL or another path such as ``mmengine/docs/x`` is not one) and checks each
against the repository root, and every relative Markdown link target (``](figures/x.png)``,
``](evaluation.md#anchor)``) of a ``.md`` file against the file's folder. Exit status 1 and
one ``file:line: path`` per dangling citation, 0 when every cited path exists.

Usage:
    python tools/misc/check_docs_paths.py [--root DIR] [PATH ...]
"""
import argparse
import os
import os.path as osp
import re
import sys
from typing import Iterable, List, Tuple

REPO_ROOT = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
SCANNED = ('README.md', 'demo', 'docs', 'projects', 'configs', 'tools', 'tests')
SUFFIXES = ('.py', '.md', '.sh', '.txt', '.cfg', '.toml', '.yml', '.yaml', '.json', '.in')
# docs/ not preceded by a path or URL character; the path ends before spaces, quotes, brackets
CITATION = re.compile(r'(?<![\w./-])docs/[\w./-]*[\w/]')
# a Markdown link or image target; URLs and pure anchors are left out below
LINK = re.compile(r'\]\(([^)\s#]+)')


def citations(text: str) -> List[Tuple[int, str]]:
    """(line number, cited path) of every ``docs/...`` citation in ``text``."""
    found = []
    for number, line in enumerate(text.splitlines(), 1):
        for match in CITATION.finditer(line):
            found.append((number, match.group(0).rstrip('/') or match.group(0)))
    return found


def relative_links(text: str) -> List[Tuple[int, str]]:
    """(line number, target) of every relative Markdown link in ``text`` (anchor dropped)."""
    found = []
    for number, line in enumerate(text.splitlines(), 1):
        for match in LINK.finditer(line):
            target = match.group(1)
            if not re.match(r'^[a-z][a-z0-9+.-]*:', target):  # not http:, mailto:, ...
                found.append((number, target))
    return found


def scanned_files(root: str, paths: Iterable[str] = SCANNED) -> List[str]:
    """Text files under ``paths`` (relative to ``root``) of the suffixes in :data:`SUFFIXES`."""
    files = []
    for path in paths:
        full = osp.join(root, path)
        if osp.isfile(full):
            files.append(full)
            continue
        for folder, dirs, names in os.walk(full):
            dirs[:] = sorted(d for d in dirs if not d.startswith('.') and d != '__pycache__')
            files += [osp.join(folder, n) for n in sorted(names) if n.endswith(SUFFIXES)]
    return files


def dangling(root: str, paths: Iterable[str] = SCANNED) -> List[str]:
    """``file:line: path`` of every cited ``docs/...`` path missing under ``root``."""
    missing = []
    for file in scanned_files(root, paths):
        with open(file, encoding='utf-8', errors='replace') as handle:
            text = handle.read()
        for number, cited in citations(text):
            if not osp.exists(osp.join(root, cited)):
                missing.append(f'{osp.relpath(file, root)}:{number}: {cited}')
        if file.endswith('.md'):
            for number, target in relative_links(text):
                if not osp.exists(osp.join(osp.dirname(file), target)):
                    missing.append(f'{osp.relpath(file, root)}:{number}: {target}')
    return list(dict.fromkeys(missing))  # a README link to docs/ is both kinds


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('paths', nargs='*', default=list(SCANNED),
                        help='files or folders to scan, relative to --root')
    parser.add_argument('--root', default=REPO_ROOT, help='repository root')
    args = parser.parse_args(argv)
    missing = dangling(args.root, args.paths)
    for line in missing:
        print(line)
    print(f'{len(missing)} dangling docs/ citations', file=sys.stderr)
    return 1 if missing else 0


if __name__ == '__main__':
    sys.exit(main())
