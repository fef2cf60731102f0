"""``letvic roadside`` and ``letvic vehicle`` end to end over loopback (both commands in one process, tiny model),
and their bad input as one-line errors."""

import json
import threading
import time

import pytest

from letvic.cli import main
from letvic.eval.results import read_results
from letvic.runtime.keys import write_key_pair

from .loopback import free_port


def test_the_two_commands_track_every_frame_and_write_results(tiny_checkpoint, short_root, tmp_path, capsys):
    private, public = write_key_pair(tmp_path / "keys")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    start = str(time.time() + 3.0)  # both load the model and open their sessions before this
    common = ["--checkpoint", str(tiny_checkpoint), "--data", str(short_root), "--start-at", start, "--threads", "1"]
    codes = {}
    vehicle = threading.Thread(target=lambda: codes.update(vehicle=main(
        ["vehicle", *common, "--listen", endpoint, "--trust", str(public), "--out", str(tmp_path / "out")])))
    roadside = threading.Thread(target=lambda: codes.update(roadside=main(
        ["roadside", *common, "--connect", endpoint, "--key", str(private), "--drop", "0.2", "--fault-seed", "1"])))
    vehicle.start()
    time.sleep(0.5)
    roadside.start()
    roadside.join(60)
    vehicle.join(60)
    assert codes == {"vehicle": 0, "roadside": 0}
    captured = capsys.readouterr()
    assert "frames 20/20" in captured.out and "link faults: drop 0.2" in captured.out
    assert "age p50" in captured.err  # the live status line
    figures = json.loads((tmp_path / "out" / "runtime.json").read_text())
    assert figures["frames"] == 20 and figures["accepted"] >= 10 and figures["fused_frames"] >= 10
    assert len(figures["per_frame"]["end_to_end_ms"]) == 20 and figures["age_ms"]["p50"] >= 25
    tracking = read_results(tmp_path / "out" / "tracking.json")
    assert len(tracking.samples) == 20 and tracking.num_boxes > 0
    assert len(read_results(tmp_path / "out" / "tracking.detection.json").samples) == 20


@pytest.mark.parametrize("argv,message", [
    (["vehicle", "--trust", "{tmp}/nope.pub", "--out", "{tmp}/o"], "nope.pub"),
    (["vehicle", "--trust", "{public}", "--out", "{tmp}/o", "--listen", "bogus"], "--listen"),
    (["vehicle", "--trust", "{public}", "--out", "{tmp}/o", "--start-at", "soon"], "--start-at"),
    (["vehicle", "--trust", "{public}", "--out", "{tmp}/o", "--split", "test"], "no frames"),
    (["vehicle", "--trust", "{public}", "--out", "{tmp}/o", "--zenoh-config", "{tmp}/nope.json5"], "--zenoh-config"),
    (["vehicle", "--trust", "{public}", "--out", "{tmp}/o", "--record", "{tmp}/run.txt"], "--record"),
    (["roadside", "--key", "{public}"], "private key"),
    (["roadside", "--key", "{tmp}/nope.key"], "nope.key"),
])
def test_bad_input_is_one_line(argv, message, tiny_checkpoint, short_root, tmp_path, capsys):
    private, public = write_key_pair(tmp_path / "keys")
    argv = [a.format(tmp=tmp_path, public=public) for a in argv]
    rc = main([argv[0], "--checkpoint", str(tiny_checkpoint), "--data", str(short_root), *argv[1:]])
    err = capsys.readouterr().err
    assert rc == 1 and message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_a_let_v_checkpoint_has_no_roadside_half(tmp_path, short_root, capsys):
    from letvic.engine.checkpoint import save_weights
    from letvic.models.config import preset
    from letvic.models.letvic import LETVIC
    from letvic.overrides import to_dict
    from dataclasses import replace

    cfg = replace(preset("tiny"), use_infrastructure=False)
    save_weights(tmp_path / "letv.safetensors", LETVIC(cfg).state_dict(), {"model": to_dict(cfg)})
    private, _ = write_key_pair(tmp_path / "keys")
    rc = main(["roadside", "--checkpoint", str(tmp_path / "letv.safetensors"), "--data", str(short_root),
               "--key", str(private)])
    assert rc == 1 and "LET-V" in capsys.readouterr().err


def test_record_writes_the_vehicle_frames_with_their_message_ages(short_root, tmp_path):
    from types import SimpleNamespace

    import numpy as np

    from letvic.commands.vehicle import record_loop
    from letvic.eval.results import FramePredictions
    from letvic.geometry.boxes import Boxes3D
    from letvic.runtime.replay import open_replay

    dataset, schedule = open_replay(str(short_root), "val")
    tracking = [FramePredictions(s.frame_id, Boxes3D.empty("vehicle_lidar"), [], np.zeros(0), np.eye(4), [])
                for s in schedule.vehicle]
    ages = [None if i % 4 == 0 else 0.03 for i in range(len(tracking))]
    loop = SimpleNamespace(schedule=schedule, dataset=dataset, tracking=tracking, ages_s=ages)
    path = record_loop(loop, tmp_path / "run.mcap")
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        frames = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/letvic/frame"])]
    assert [f["frame_id"] for f in frames] == [s.frame_id for s in schedule.vehicle]
    assert [f["message_age_s"] for f in frames] == ages
    assert [f["vehicle_only"] for f in frames] == [a is None for a in ages]
    assert all(f["gt_boxes"] == 2 for f in frames)
