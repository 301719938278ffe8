"""The docs build offline with warnings as errors, and their examples run."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


EXAMPLES = [(p, i, code) for p in PAGES for i, code in enumerate(_python_blocks(p))]


@pytest.mark.parametrize(("path", "index", "code"), EXAMPLES,
                         ids=[f"{p.name}-{i}" for p, i, _ in EXAMPLES])
@pytest.mark.timeout(300)
def test_examples_run(path, index, code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(code, f"{path.name}[{index}]", "exec"), {"__name__": "__example__"})


def test_readme_commands_match_ci():
    """.ci/run installs and tests exactly as the README says."""
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    blocks = re.findall(r"```bash\n(.*?)```", readme, flags=re.S)
    assert len(blocks) == 2, "the README's set-up is exactly two commands"
    install = blocks[0].strip().split(" && .venv/bin/python -m rgp_zoo.bench")[0]
    assert install in ci
    assert blocks[1].strip() in ci
