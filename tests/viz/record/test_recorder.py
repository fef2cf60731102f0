"""The recording API: format by suffix, the missing-library message, temporaries, time order, a vehicle loop."""

import sys

import numpy as np
import pytest

from letvic.errors import ConfigError
from letvic.viz.record.recorder import Recorder, RecordingFormat, check_recording_path


def test_format_by_suffix(tmp_path):
    assert RecordingFormat.of("a/run.rrd") is RecordingFormat.RERUN
    assert RecordingFormat.of("run.MCAP") is RecordingFormat.MCAP
    for bad in ("run.txt", "run", "run.rrd.json"):
        with pytest.raises(ConfigError, match=r"--out .*expected a \.rrd \(Rerun\) or \.mcap"):
            RecordingFormat.of(bad, "--out")


@pytest.mark.parametrize("suffix, module", [(".rrd", "rerun"), (".mcap", "mcap.writer")])
def test_missing_library_names_the_extra(tmp_path, monkeypatch, suffix, module):
    monkeypatch.setitem(sys.modules, module, None)  # import of it raises ImportError
    with pytest.raises(ConfigError, match=r'pip install -e "\.\[viz3d\]"'):
        check_recording_path(tmp_path / f"run{suffix}", "--record")
    with pytest.raises(ConfigError, match="viz3d"):
        Recorder(tmp_path / f"run{suffix}")
    assert list(tmp_path.iterdir()) == []  # nothing written, no temporary left


def test_output_path_checks(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ConfigError, match="is a file, not a folder"):
        check_recording_path(blocker / "run.rrd", "--out")
    (tmp_path / "dir.mcap").mkdir()
    with pytest.raises(ConfigError, match="is a folder"):
        check_recording_path(tmp_path / "dir.mcap", "--out")
    with pytest.raises(ConfigError, match="also an input"):
        check_recording_path(blocker.with_suffix(".rrd"), "--out", inputs=[blocker.with_suffix(".rrd")])


@pytest.mark.parametrize("suffix", [".rrd", ".mcap"])
def test_a_failed_loop_leaves_no_file(tmp_path, dataset, suffix):
    out = tmp_path / f"run{suffix}"
    with pytest.raises(RuntimeError):
        with Recorder(out) as recorder:
            recorder.add_frame(dataset[0])
            raise RuntimeError("the model crashed")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("suffix", [".rrd", ".mcap"])
def test_vehicle_loop_api(tmp_path, dataset, gt_predictions, suffix, read_rrd, read_mcap):
    """What a vehicle loop (a cooperative runtime) does: add_frame with its measured message age."""
    predictions = gt_predictions(dataset)
    out = tmp_path / f"loop{suffix}"
    recorder = Recorder(out, trail_seconds=1.0)
    seq = dataset.sequences()["0000"]
    for k, i in enumerate(seq):
        frame = dataset[i]
        used = k != 2  # the runtime had no fresh message at the third frame
        recorded = recorder.add_frame(frame, predictions[frame.frame_id], message_age_s=0.1 * (k + 1) if used else None,
                                      vehicle_only=not used)
        assert recorded.index == k
    assert not out.exists()  # written beside, renamed by close()
    assert recorder.close() == out and out.is_file()
    recorder.close()  # twice is fine
    with pytest.raises(ValueError, match="closed"):
        recorder.add_frame(dataset[0])
    assert recorder.frames == 4 and recorder.vehicle_only_frames == 1
    if suffix == ".rrd":
        rows = read_rrd(out)
        ages = [r["Scalars:scalars"][0] for r in rows["/infrastructure/message_age_s"]]
        only = [r["Scalars:scalars"][0] for r in rows["/infrastructure/vehicle_only"]]
    else:
        _, messages = read_mcap(out)
        infos = [m for _, m in messages["/letvic/frame"]]
        ages = [i["message_age_s"] for i in infos if i["message_age_s"] is not None]
        only = [float(i["vehicle_only"]) for i in infos]
    assert ages == pytest.approx([0.1, 0.2, 0.4]) and only == [0.0, 0.0, 1.0, 0.0]


def test_time_must_not_go_back_within_a_sequence(tmp_path, dataset):
    with Recorder(tmp_path / "run.mcap") as recorder:
        recorder.add_frame(dataset[1])
        with pytest.raises(ValueError, match="older than frame 000001"):
            recorder.add_frame(dataset[0])
        recorder.add_frame(dataset[4])  # another sequence starts its own clock (and map origin)
        np.testing.assert_allclose(recorder.add_frame(dataset[5]).map_origin,
                                   dataset[4].vehicle.T_world_from_lidar[:3, 3])
