"""The guide's Python chapter: every code block that begins with an ``import`` runs as it
stands, from the repository's root (the other blocks are fragments of a session)."""

import os
import re

import pytest

from conftest import REPO

GUIDE = REPO / "docs" / "guide" / "src" / "python.md"


def _blocks():
    text = GUIDE.read_text(encoding="utf-8")
    blocks = re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)
    return [b for b in blocks if re.match(r"(import|from) ", b)]


def test_the_chapter_has_runnable_blocks():
    assert len(_blocks()) >= 2


@pytest.mark.parametrize("index", range(len(_blocks())))
def test_a_guide_block_runs(index, monkeypatch):
    monkeypatch.chdir(REPO)
    code = _blocks()[index]
    exec(compile(code, f"{GUIDE.name} block {index}", "exec"), {"__name__": "guide"})
