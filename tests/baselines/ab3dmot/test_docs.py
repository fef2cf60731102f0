import contextlib
import io
import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[3] / "docs" / "baselines.md"


def test_quick_start_runs():
    text = DOC.read_text()
    section = text[text.index("## AB3DMOT") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(DOC), "exec"), {})
    lines = out.getvalue().splitlines()
    assert len(lines) == 5
    assert lines[0].startswith("0 []") and lines[2].startswith("2 [1]")
