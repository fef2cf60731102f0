"""Shared test helpers, and a test environment that does not depend on the machine it runs on.

Set here, before any test imports numpy or torch (a variable already set in the environment wins):

- ``OMP_NUM_THREADS``, ``MKL_NUM_THREADS``, ``OPENBLAS_NUM_THREADS``: min(2, the CPUs available). The
  thread pools of torch, OpenMP and BLAS otherwise follow the machine's core count (64 threads per
  process on a 64-core machine, oversubscribed where a test starts processes); 2 is the figure of the
  2-core machine the suite's timings and thresholds were set on.
- ``MPLBACKEND=Agg``: no display needed, no interactive backend probed (matplotlib's own DejaVu fonts
  are used; no system font is needed).
- ``PYTHONUTF8=1``: subprocesses (the CLI, scripts) read and write UTF-8 whatever the locale.
- hypothesis: the profile "letvic", without an example database and derandomised (the same
  examples on every machine and every run); ``pytest --hypothesis-profile default`` explores at
  random, with its database, as hypothesis does by default.

No test writes into the checkout, which may be read-only: outputs go to ``tmp_path``; the caches of
pytest (``.pytest_cache``, a warning where it cannot write) and of hypothesis (``.hypothesis/constants``,
skipped silently) are optional.

Floats written by letvic follow :mod:`letvic.data.precision`; tests that compare files with committed
ones allow its rounding step (tests/data/test_fixture.py).
"""

from __future__ import annotations

import importlib.util
import os
import stat
import sys
from pathlib import Path
from types import ModuleType

import pytest


def _cpus_available() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


_THREADS = str(min(2, _cpus_available()))
for _var, _value in (("OMP_NUM_THREADS", _THREADS), ("MKL_NUM_THREADS", _THREADS), ("OPENBLAS_NUM_THREADS", _THREADS),
                     ("MPLBACKEND", "Agg"), ("PYTHONUTF8", "1")):
    os.environ.setdefault(_var, _value)

from hypothesis import settings  # noqa: E402

settings.register_profile("letvic", database=None, derandomize=True)
settings.load_profile("letvic")

REPO = Path(__file__).resolve().parents[1]


def pytest_configure(config) -> None:
    """torch imported before this file (by a plugin) did not see OMP_NUM_THREADS: set its pool here."""
    threads = os.environ["OMP_NUM_THREADS"]
    if "torch" in sys.modules and threads.isdigit():
        sys.modules["torch"].set_num_threads(int(threads))


def _load_script(relative: str) -> ModuleType:
    """Import a repository script that is not part of the package (``"benchmarks/run_summary.py"``)."""
    path = REPO / relative
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module  # dataclasses look their module up there
    try:
        spec.loader.exec_module(module)
    finally:
        del sys.modules[path.stem]
    return module


@pytest.fixture
def load_script():
    """``load_script("benchmarks/x.py")``: the script imported as a module."""
    return _load_script


@pytest.fixture
def stub_letvic(tmp_path):
    """``stub_letvic(text)``: a stand-in ``letvic`` executable with the (bash) source ``text`` first on PATH;
    returns the environment for the script under test, whose ``CALLS`` names a file the stand-in may
    append its arguments to (tests of the benchmark shell scripts)."""
    def make(text: str) -> dict[str, str]:
        bin_dir = tmp_path / "bin"
        bin_dir.mkdir(exist_ok=True)
        stub = bin_dir / "letvic"
        stub.write_text(text)
        stub.chmod(stub.stat().st_mode | stat.S_IEXEC)
        return dict(os.environ, PATH=f"{bin_dir}{os.pathsep}{os.environ['PATH']}", CALLS=str(tmp_path / "calls.txt"))
    return make
