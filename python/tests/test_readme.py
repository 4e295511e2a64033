"""The README's Python snippet runs as printed (from the repository root)."""

import os
import re


def test_readme_python_snippet_runs(root, capsys):
    text = (root / "README.md").read_text()
    m = re.search(r"<!-- python-snippet -->\s*```python\n(.*?)```", text, re.S)
    assert m, "README.md: the ```python block after <!-- python-snippet --> is missing"
    code = m.group(1)
    lines = [line for line in code.splitlines() if line.strip()]
    assert len(lines) <= 10, f"the snippet has {len(lines)} lines, the promise is at most 10"
    cwd = os.getcwd()
    os.chdir(root)
    try:
        exec(compile(code, "README.md", "exec"), {})
    finally:
        os.chdir(cwd)
    out = capsys.readouterr().out
    assert "success" in out, out
