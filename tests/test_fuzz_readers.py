"""Property-based tests of every reader of user files (issue 18): arbitrary bytes and mutated valid files
give either a valid result or a one-line ``letvic`` error naming the file - never another exception.

Readers: the PCD reader, the SPD JSON loader and calibration parser, ``SPDDataset`` over mutated
data_info / split / label files, the results reader, the checkpoint loader. The default suite runs
``FUZZ_EXAMPLES`` examples per property (a few hundred in all); the ``slow`` copies run
``LETVIC_FUZZ_EXAMPLES`` each (default 20000: about 1.2e5 in all, ``pytest -m slow tests/test_fuzz_readers.py``).
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from letvic.errors import LetvicError

FIXTURE = Path(__file__).resolve().parent / "fixtures/spd_mini"
FUZZ_EXAMPLES = 60
SLOW_EXAMPLES = int(os.environ.get("LETVIC_FUZZ_EXAMPLES", "20000"))

_json_leaf = (st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=True, allow_infinity=True)
              | st.text(max_size=8) | st.sampled_from(["", "-1", "000001", "0000", "nan", "1e999", "velodyne/000000.pcd"]))
json_values = st.recursive(_json_leaf, lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=6), c, max_size=3),
                           max_leaves=6)


def _paths(obj: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path (tuple of keys / indices) into a JSON value, the root included."""
    out = [prefix]
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out += _paths(v, prefix + (i,))
    return out


@st.composite
def mutated_json(draw, valid: Any) -> Any:
    """``valid`` with 1-3 edits: a value replaced by an arbitrary JSON value, a key or item removed, or a
    list item duplicated."""
    obj = copy.deepcopy(valid)
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(obj)
        path = draw(st.sampled_from(paths))
        action = draw(st.sampled_from(["replace", "replace", "delete", "duplicate"]))
        if not path:
            if action == "replace":
                obj = draw(json_values)
            continue
        parent = obj
        for key in path[:-1]:
            parent = parent[key]
        last = path[-1]
        if action == "replace":
            parent[last] = draw(json_values)
        elif action == "delete":
            del parent[last]
        elif isinstance(parent, list):
            parent.insert(last, copy.deepcopy(parent[last]))
    return obj


@st.composite
def mutated_bytes(draw, valid: bytes) -> bytes:
    """``valid`` truncated, with bytes overwritten, inserted or removed (1-4 edits)."""
    data = bytearray(valid)
    for _ in range(draw(st.integers(1, 4))):
        action = draw(st.sampled_from(["flip", "insert", "delete", "truncate", "digits"]))
        pos = draw(st.integers(0, max(0, len(data) - 1)))
        if action == "flip" and data:
            data[pos] = draw(st.integers(0, 255))
        elif action == "insert":
            data[pos:pos] = draw(st.binary(min_size=1, max_size=8))
        elif action == "delete":
            del data[pos:pos + draw(st.integers(1, 16))]
        elif action == "truncate":
            del data[pos:]
        else:  # a number in the text changed (header fields, JSON numbers)
            head = bytes(data[:2000])
            starts = [i for i in range(len(head)) if head[i:i + 1].isdigit() and (i == 0 or not head[i - 1:i].isdigit())]
            if starts:
                i = draw(st.sampled_from(starts))
                j = i
                while j < len(data) and data[j:j + 1].isdigit():
                    j += 1
                data[i:j] = draw(st.sampled_from([b"0", b"1", b"-1", b"99999999", b"4294967295", b"nan", b"3"]))
    return bytes(data)


def _check_error(exc: LetvicError, path: Path) -> None:
    text = str(exc)
    assert "\n" not in text, text
    assert str(path) in text or path.name in text, text


def _fuzz(examples: int):
    return settings(max_examples=examples, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                    HealthCheck.function_scoped_fixture, HealthCheck.data_too_large])


# ============================================================================ PCD

def _pcd_samples() -> dict[str, bytes]:
    import tempfile

    from letvic.data.pcd import PCD_ENCODINGS, write_pcd

    rng = np.random.default_rng(0)
    pts = rng.normal(0, 20, (40, 4)).astype(np.float32)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for enc in PCD_ENCODINGS:
            write_pcd(Path(tmp) / "p.pcd", pts, enc)
            out[enc] = (Path(tmp) / "p.pcd").read_bytes()
    return out


PCD_SAMPLES = _pcd_samples()


def _read_pcd_property(tmp: Path, data: bytes) -> None:
    from letvic.data.pcd import read_pcd_with_count

    path = tmp / "fuzz.pcd"
    path.write_bytes(data)
    try:
        points, dropped, clipped = read_pcd_with_count(path)
    except LetvicError as exc:
        _check_error(exc, path)
        return
    assert points.dtype == np.float32 and points.ndim == 2 and points.shape[1] == 4
    assert np.isfinite(points).all() and dropped >= 0 and clipped >= 0
    assert ((points[:, 3] >= 0) & (points[:, 3] <= 255)).all()  # intensities clipped into 0-255


pcd_inputs = (st.sampled_from(sorted(PCD_SAMPLES)).flatmap(lambda e: mutated_bytes(PCD_SAMPLES[e]))
              | st.binary(max_size=600)
              | st.binary(max_size=200).map(lambda b: PCD_SAMPLES["ascii"][:180] + b))


@_fuzz(FUZZ_EXAMPLES)
@given(data=pcd_inputs)
def test_pcd_reader_fuzz(tmp_path, data):
    _read_pcd_property(tmp_path, data)


@pytest.mark.slow
@_fuzz(SLOW_EXAMPLES)
@given(data=pcd_inputs)
def test_pcd_reader_fuzz_slow(tmp_path, data):
    _read_pcd_property(tmp_path, data)


# ============================================================================ JSON loader and calibrations

CALIB = {
    "lidar_to_novatel": json.loads((FIXTURE / "vehicle-side/calib/lidar_to_novatel/000000.json").read_text()),
    "novatel_to_world": json.loads((FIXTURE / "vehicle-side/calib/novatel_to_world/000000.json").read_text()),
    "virtuallidar_to_world": json.loads(
        (FIXTURE / "infrastructure-side/calib/virtuallidar_to_world/000500.json").read_text()),
}


def _calib_property(tmp: Path, kind: str, data: bytes) -> None:
    from letvic.data.spd_calib import CalibKind, read_calibration

    path = tmp / f"{kind}.json"
    path.write_bytes(data)
    try:
        T = read_calibration(path, CalibKind(kind))
    except LetvicError as exc:
        _check_error(exc, path)
        return
    assert T.shape == (4, 4) and np.isfinite(T).all()
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-6)


calib_inputs = st.sampled_from(sorted(CALIB)).flatmap(lambda k: st.tuples(st.just(k), st.one_of(
    mutated_json(CALIB[k]).map(lambda o: json.dumps(o).encode()),
    mutated_bytes(json.dumps(CALIB[k]).encode()),
    st.binary(max_size=64))))


@_fuzz(FUZZ_EXAMPLES)
@given(case=calib_inputs)
def test_calibration_reader_fuzz(tmp_path, case):
    _calib_property(tmp_path, *case)


@pytest.mark.slow
@_fuzz(SLOW_EXAMPLES)
@given(case=calib_inputs)
def test_calibration_reader_fuzz_slow(tmp_path, case):
    _calib_property(tmp_path, *case)


# ============================================================================ SPDDataset over mutated index / label files

SPD_FILES = ["vehicle-side/data_info.json", "infrastructure-side/data_info.json", "cooperative/data_info.json",
             "cooperative-split-data-spd.json", "cooperative/label/000001.json", "vehicle-side/label/lidar/000002.json"]
SPD_VALID = {name: json.loads((FIXTURE / name).read_text()) for name in SPD_FILES}


@pytest.fixture(scope="module")
def spd_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("fuzz") / "spd"
    shutil.copytree(FIXTURE, root)
    return root


def _spd_property(root: Path, name: str, data: bytes) -> None:
    from letvic.data.spd_reader import SPDDataset

    path = root / name
    original = (FIXTURE / name).read_bytes()
    path.write_bytes(data)
    try:
        try:
            ds = SPDDataset(root, split="train" if "split" in name else None)
            for i in range(len(ds)):
                frame = ds.get(i, load_points=False)
                assert np.isfinite(frame.gt.boxes.center).all() and np.isfinite(frame.latency_s)
        except LetvicError as exc:
            text = str(exc)
            assert "\n" not in text, text
            assert str(root) in text or "latency" in text or "split" in text, text
    finally:
        path.write_bytes(original)


spd_inputs = st.sampled_from(SPD_FILES).flatmap(lambda n: st.tuples(st.just(n), st.one_of(
    mutated_json(SPD_VALID[n]).map(lambda o: json.dumps(o).encode()),
    mutated_json(SPD_VALID[n]).map(lambda o: json.dumps(o).encode()),
    mutated_bytes(json.dumps(SPD_VALID[n]).encode()))))


@_fuzz(FUZZ_EXAMPLES)
@given(case=spd_inputs)
def test_spd_dataset_fuzz(spd_root, case):
    _spd_property(spd_root, *case)


@pytest.mark.slow
@_fuzz(SLOW_EXAMPLES)
@given(case=spd_inputs)
def test_spd_dataset_fuzz_slow(spd_root, case):
    _spd_property(spd_root, *case)


# ============================================================================ results reader

def _results_sample() -> dict:
    entry = {"sample_token": "000010", "translation": [1.0, 2.0, 0.5], "size": [1.9, 4.5, 1.6],
             "rotation": [0.9, 0.0, 0.0, 0.43588989], "velocity": [0.5, 0.0], "tracking_id": "7",
             "tracking_name": "car", "tracking_score": 0.8}
    second = dict(entry, tracking_id="8", tracking_name="pedestrian", translation=[5.0, 1.0, 0.9])
    return {"meta": {"use_camera": False, "use_lidar": True},
            "results": {"000010": [entry, second], "000011": [dict(entry, sample_token="000011")]}}


RESULTS = _results_sample()


def _results_property(tmp: Path, data: bytes) -> None:
    from letvic.eval.results import read_results

    path = tmp / "results.json"
    path.write_bytes(data)
    try:
        results = read_results(path, known_tokens=["000010", "000011", "000012"])
    except LetvicError as exc:
        _check_error(exc, path)
        return
    for sample in results.samples.values():
        b = sample.boxes
        assert np.isfinite(b.center).all() and (b.size > 0).all() and np.isfinite(b.yaw).all()
        assert ((sample.score >= 0) & (sample.score <= 1)).all()


results_inputs = st.one_of(mutated_json(RESULTS).map(lambda o: json.dumps(o).encode()),
                           mutated_json(RESULTS).map(lambda o: json.dumps(o).encode()),
                           mutated_bytes(json.dumps(RESULTS).encode()), st.binary(max_size=64))


@_fuzz(FUZZ_EXAMPLES)
@given(data=results_inputs)
def test_results_reader_fuzz(tmp_path, data):
    _results_property(tmp_path, data)


@pytest.mark.slow
@_fuzz(SLOW_EXAMPLES)
@given(data=results_inputs)
def test_results_reader_fuzz_slow(tmp_path, data):
    _results_property(tmp_path, data)


# ============================================================================ checkpoint loader

def _checkpoint_sample() -> bytes:
    import tempfile

    import torch

    from letvic.engine.checkpoint import save_weights

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "c.safetensors"
        save_weights(path, {"a.weight": torch.arange(6, dtype=torch.float32).reshape(2, 3),
                            "a.count": torch.tensor([3], dtype=torch.int64)},
                     {"step": 3, "model": {"x": 1}})
        return path.read_bytes()


CHECKPOINT = _checkpoint_sample()


def _checkpoint_property(tmp: Path, data: bytes) -> None:
    from letvic.engine.checkpoint import load_weights

    path = tmp / "fuzz.safetensors"
    path.write_bytes(data)
    try:
        tensors, metadata = load_weights(path)
    except LetvicError as exc:
        _check_error(exc, path)
        return
    assert isinstance(metadata, dict)
    for t in tensors.values():
        assert not t.is_floating_point() or bool(t.isfinite().all())


def _metadata_edit(meta_text: bytes) -> st.SearchStrategy[bytes]:
    """The checkpoint with its JSON metadata string mutated (header length fixed up)."""
    n = struct.unpack("<Q", CHECKPOINT[:8])[0]
    header = json.loads(CHECKPOINT[8:8 + n])

    def rebuild(new_meta: bytes) -> bytes:
        h = dict(header)
        h["__metadata__"] = {"letvic": new_meta.decode("utf-8", "replace")}
        raw = json.dumps(h).encode()
        return struct.pack("<Q", len(raw)) + raw + CHECKPOINT[8 + n:]

    return mutated_bytes(meta_text).map(rebuild)


checkpoint_inputs = st.one_of(mutated_bytes(CHECKPOINT), mutated_bytes(CHECKPOINT),
                              _metadata_edit(json.dumps({"step": 3, "model": {"x": 1}}).encode()),
                              st.binary(max_size=64))


@_fuzz(FUZZ_EXAMPLES)
@given(data=checkpoint_inputs)
def test_checkpoint_loader_fuzz(tmp_path, data):
    _checkpoint_property(tmp_path, data)


@pytest.mark.slow
@_fuzz(SLOW_EXAMPLES)
@given(data=checkpoint_inputs)
def test_checkpoint_loader_fuzz_slow(tmp_path, data):
    _checkpoint_property(tmp_path, data)


# ============================================================================ V2X-Sim tables

V2XSIM = Path(__file__).resolve().parent / "fixtures/v2xsim_mini"
V2XSIM_TABLES = ["v2.0-mini/sample_data.json", "v2.0-mini/sample_annotation.json", "v2.0-mini/ego_pose.json",
                 "v2.0-mini/calibrated_sensor.json", "v2.0-mini/scene.json", "v2.0-mini/sample.json"]
V2XSIM_VALID = {name: json.loads((V2XSIM / name).read_text()) for name in V2XSIM_TABLES}


@pytest.fixture(scope="module")
def v2xsim_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("fuzz") / "v2xsim"
    shutil.copytree(V2XSIM, root)
    return root


def _v2xsim_property(root: Path, name: str, data: bytes) -> None:
    from letvic.data.v2xsim_reader import V2XSimDataset

    path = root / name
    original = (V2XSIM / name).read_bytes()
    path.write_bytes(data)
    try:
        try:
            ds = V2XSimDataset(root)
            for i in range(len(ds)):
                frame = ds.get(i, load_points=False)
                assert np.isfinite(frame.gt.boxes.center).all() and np.isfinite(frame.latency_s)
        except LetvicError as exc:
            text = str(exc)
            assert "\n" not in text, text
            assert str(root) in text, text
    finally:
        path.write_bytes(original)


v2xsim_inputs = st.sampled_from(V2XSIM_TABLES).flatmap(lambda n: st.tuples(st.just(n), st.one_of(
    mutated_json(V2XSIM_VALID[n]).map(lambda o: json.dumps(o).encode()),
    mutated_bytes(json.dumps(V2XSIM_VALID[n]).encode()))))


@_fuzz(FUZZ_EXAMPLES)
@given(case=v2xsim_inputs)
def test_v2xsim_tables_fuzz(v2xsim_root, case):
    _v2xsim_property(v2xsim_root, *case)


@pytest.mark.slow
@_fuzz(SLOW_EXAMPLES // 4)
@given(case=v2xsim_inputs)
def test_v2xsim_tables_fuzz_slow(v2xsim_root, case):
    _v2xsim_property(v2xsim_root, *case)


# ============================================================================ a run folder's config.json (--resume)

def _train_config_text() -> bytes:
    from letvic.engine.trainer import TrainConfig
    from letvic.overrides import to_dict

    return json.dumps(to_dict(TrainConfig.for_preset("tiny"))).encode()


TRAIN_CONFIG = _train_config_text()


def _train_config_property(tmp: Path, data: bytes) -> None:
    from letvic.engine.trainer import _resumable_config

    run = tmp / "run"
    run.mkdir(exist_ok=True)
    (run / "config.json").write_bytes(data)
    for name in ("last.safetensors", "last.state.pt"):
        (run / name).write_bytes(b"")
    try:
        _resumable_config(run)
    except LetvicError as exc:
        assert "\n" not in str(exc) and str(run) in str(exc), str(exc)


train_config_inputs = st.one_of(mutated_json(json.loads(TRAIN_CONFIG)).map(lambda o: json.dumps(o).encode()),
                                mutated_bytes(TRAIN_CONFIG))


@_fuzz(FUZZ_EXAMPLES)
@given(data=train_config_inputs)
def test_train_config_fuzz(tmp_path, data):
    _train_config_property(tmp_path, data)


@pytest.mark.slow
@_fuzz(SLOW_EXAMPLES // 4)
@given(data=train_config_inputs)
def test_train_config_fuzz_slow(tmp_path, data):
    _train_config_property(tmp_path, data)
