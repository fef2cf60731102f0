"""The README's quick start: its two commands exist as written, and the main job runs (slow)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_readme_starts_with_the_two_commands():
    readme = (ROOT / "README.md").read_text()
    block = re.search(r"```bash\n(.*?)```", readme, re.S).group(1).splitlines()
    assert [line.split("#")[0].strip() for line in block[:2]] == ["bash scripts/demo.sh", "bash scripts/test.sh"]
    assert "bash scripts/test.sh" in (ROOT / ".ci" / "run").read_text()
    assert "letvic demo" in (ROOT / "scripts" / "demo.sh").read_text()


@pytest.mark.slow
def test_demo_main_job_runs(tmp_path):
    """``letvic demo`` with the shipped models on a freshly simulated scene set (a few minutes)."""
    from letvic.engine.demo import SHIPPED

    missing = [str(p) for p in SHIPPED.values() if not p.is_file()]
    assert not missing, f"shipped checkpoints missing: {missing}"
    out = subprocess.run([sys.executable, "-m", "letvic", "demo", "--out", str(tmp_path / "demo"), "--draw-frames",
                          "3", "--no-progress"], capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "LET-VIC" in out.stdout and (tmp_path / "demo" / "tracks.gif").is_file()
