# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""tools/misc/check_docs_paths.py: every cited docs/ path exists, and a dangling one is caught."""
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO_ROOT / 'tools' / 'misc'))
import check_docs_paths  # noqa: E402


def test_every_cited_docs_path_exists():
    """README, demo, docs, projects, configs, tools and tests cite only existing docs/ paths."""
    assert check_docs_paths.dangling(str(REPO_ROOT)) == []


def test_a_dangling_citation_is_flagged(tmp_path):
    (tmp_path / 'docs').mkdir()
    (tmp_path / 'docs' / 'figures').mkdir()
    (tmp_path / 'docs' / 'figures' / 'a.png').write_bytes(b'')
    (tmp_path / 'docs' / 'page.md').write_text(
        '# page\n![a](figures/a.png) [web](https://example.org/x.md) [up](#page)\n'
        '![b](figures/b.png) and [other](other.md#section)\n')
    (tmp_path / 'tools').mkdir()
    docs = 'docs/'  # not written out: this file would cite the paths itself
    missing = docs + 'no_such_page.md'
    (tmp_path / 'tools' / 'tool.py').write_text(
        f'"""Usage: see {docs}page.md#options and {docs}page.md."""\n'
        '# https://example.org/project/docs/remote.md and mmengine/docs/x.md are no citations\n'
        f'# the options: {missing}.\n')
    (tmp_path / 'README.md').write_text(f'[page]({docs}page.md), [gone]({missing})\n')
    assert check_docs_paths.dangling(str(tmp_path)) == [
        f'README.md:1: {missing}', f'{docs}page.md:3: figures/b.png',
        f'{docs}page.md:3: other.md', f'tools/tool.py:3: {missing}']
    proc = subprocess.run([sys.executable, str(REPO_ROOT / 'tools' / 'misc' /
                                               'check_docs_paths.py'), '--root', str(tmp_path)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert f'tools/tool.py:3: {missing}' in proc.stdout
    (tmp_path / missing).write_text('now it exists\n')
    (tmp_path / 'docs' / 'other.md').write_text('# other\n')
    (tmp_path / 'docs' / 'figures' / 'b.png').write_bytes(b'')
    assert check_docs_paths.main(['--root', str(tmp_path)]) == 0
