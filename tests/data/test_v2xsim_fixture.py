"""The bundled V2X-Sim fixture tests/fixtures/v2xsim_mini is its script's output, compared CPU-stably.

The script writes every float at the fixed precision of :mod:`letvic.data.precision`, so a run on
another CPU differs from the committed copy by at most a rounding step in a rare value. The
comparison is therefore exact on the file list, every JSON key, string, integer and list length
and every sweep's point count, and within ``JSON_TOLERANCE`` / ``BIN_TOLERANCE`` on numbers; bytes
of computed floats are never compared across runs (only two runs in one process, equal by construction).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
FIXTURE = REPO / "tests/fixtures/v2xsim_mini"
#: JSON numbers (metres, quaternion components): ten steps of the finest length rule (1e-6 m).
JSON_TOLERANCE = 1e-5
#: .bin values (metres, intensity, ring): a few steps of the 1e-5 grid and of float32 at 100 m.
BIN_TOLERANCE = 1e-4


def _files(root: Path) -> list[str]:
    return [p.relative_to(root).as_posix() for p in sorted(root.rglob("*")) if p.is_file()]


def _json_differences(a, b, where: str, out: list[str]) -> None:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and (isinstance(a, float) or isinstance(b, float)):
        if not abs(a - b) <= JSON_TOLERANCE:
            out.append(f"{where}: {a!r} != {b!r}")
    elif type(a) is not type(b):
        out.append(f"{where}: {type(a).__name__} {a!r} != {type(b).__name__} {b!r}")
    elif isinstance(a, dict):
        if list(a) != list(b):
            out.append(f"{where}: keys {list(a)} != {list(b)}")
        else:
            for k in a:
                _json_differences(a[k], b[k], f"{where}.{k}", out)
    elif isinstance(a, list):
        if len(a) != len(b):
            out.append(f"{where}: {len(a)} items != {len(b)}")
        else:
            for i, (x, y) in enumerate(zip(a, b)):
                _json_differences(x, y, f"{where}[{i}]", out)
    elif a != b:
        out.append(f"{where}: {a!r} != {b!r}")


def _differences(new: Path, committed: Path) -> list[str]:
    files = _files(new)
    if files != _files(committed):
        return [f"file lists differ: only regenerated {sorted(set(files) - set(_files(committed)))}, "
                f"only committed {sorted(set(_files(committed)) - set(files))}"]
    out: list[str] = []
    for rel in files:
        a, b = new / rel, committed / rel
        if rel.endswith(".json"):
            _json_differences(json.loads(a.read_text(encoding="utf-8")), json.loads(b.read_text(encoding="utf-8")),
                              rel, out)
        elif rel.endswith(".bin"):
            pa, pb = np.fromfile(a, dtype="<f4"), np.fromfile(b, dtype="<f4")
            if pa.shape != pb.shape:
                out.append(f"{rel}: {pa.size} values != {pb.size}")
            elif not np.allclose(pa, pb, rtol=0.0, atol=BIN_TOLERANCE):
                out.append(f"{rel}: values differ by up to {np.abs(pa - pb).max():.3g}")
        elif a.read_bytes() != b.read_bytes():  # the map PNG: constant bytes, no computed float
            out.append(f"{rel}: bytes differ")
    return out


def test_committed_fixture_is_the_script_output(tmp_path, load_script):
    module = load_script("scripts/make_v2xsim_fixture.py")
    module.make_fixture(tmp_path / "v2xsim_mini")
    differences = _differences(tmp_path / "v2xsim_mini", FIXTURE)
    assert not differences, ("regenerate it with `python scripts/make_v2xsim_fixture.py`:\n"
                             + "\n".join(differences[:20]))
    assert sum(p.stat().st_size for p in FIXTURE.rglob("*") if p.is_file()) <= 1_000_000


def test_the_comparison_sees_a_real_change(tmp_path):
    import shutil

    root = tmp_path / "v2xsim_mini"
    shutil.copytree(FIXTURE, root)
    assert _differences(root, FIXTURE) == []
    table = root / "v2.0-mini/sample_annotation.json"
    rows = json.loads(table.read_text(encoding="utf-8"))
    rows[3]["translation"][0] += 1e-3
    table.write_text(json.dumps(rows), encoding="utf-8")
    sweep = next(root.rglob("*.pcd.bin"))
    values = np.fromfile(sweep, dtype="<f4")
    values[11] += 1e-3
    values.tofile(sweep)
    found = _differences(root, FIXTURE)
    assert len(found) == 2, found
    assert found[0].startswith("sweeps/") and "values differ" in found[0]
    assert found[1].startswith("v2.0-mini/sample_annotation.json[3].translation[0]: ")


def test_the_script_output_is_byte_identical_within_a_process(tmp_path, load_script):
    module = load_script("scripts/make_v2xsim_fixture.py")
    module.make_fixture(tmp_path / "a")
    module.make_fixture(tmp_path / "b")
    assert _files(tmp_path / "a") == _files(tmp_path / "b")
    for rel in _files(tmp_path / "a"):
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel


def test_committed_fixture_is_at_the_fixed_precision():
    from letvic.data.precision import UNIT_DECIMALS, fixed, fixed_points

    def floats(obj):
        if isinstance(obj, float):
            yield obj
        elif isinstance(obj, dict):
            for v in obj.values():
                yield from floats(v)
        elif isinstance(obj, list):
            for v in obj:
                yield from floats(v)

    values = [v for p in FIXTURE.rglob("*.json") for v in floats(json.loads(p.read_text(encoding="utf-8")))]
    assert len(values) > 300 and [v for v in values if fixed(v, UNIT_DECIMALS) != v] == []
    for p in FIXTURE.rglob("*.pcd.bin"):
        points = np.fromfile(p, dtype="<f4").reshape(-1, 5)
        np.testing.assert_array_equal(fixed_points(points[:, :4]), points[:, :4], err_msg=str(p))
        np.testing.assert_array_equal(np.rint(points[:, 4]), points[:, 4])
