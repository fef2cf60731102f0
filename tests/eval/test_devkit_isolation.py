"""Only letvic/eval/devkit.py imports nuscenes; importing the eval package does not load the devkit."""

import re
import subprocess
import sys
from pathlib import Path

import letvic

SRC = Path(letvic.__file__).parent


def test_only_the_adapter_imports_nuscenes():
    pattern = re.compile(r"^\s*(from|import)\s+nuscenes\b", re.MULTILINE)
    offenders = sorted(
        str(p.relative_to(SRC)) for p in SRC.rglob("*.py") if pattern.search(p.read_text())
    )
    assert offenders == ["eval/devkit.py"]


def test_eval_package_import_is_light():
    code = "import sys, letvic.eval, letvic.commands.evaluate; print('nuscenes' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
