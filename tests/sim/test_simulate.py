"""End to end: determinism, the infrastructure clock phase, SPD round trip with the planted calibration
error, preset statistics, and the ``letvic simulate`` command."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from letvic.data.spd_reader import SPDDataset
from letvic.data.spd_writer import SPDWriter
from letvic.data.structures import DatasetSplit
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import invert, transform_points
from letvic.sim.config import PRESETS, SimConfig, preset
from letvic.sim.simulate import INFRA_FRAME_ID_BASE, make_split, simulate, simulate_sequence
from letvic.errors import ConfigError


def tiny(**changes) -> SimConfig:
    """A cut-down config: coarse sensors, short sequences, short warm-up."""
    base = SimConfig()
    cfg = SimConfig(
        sequences=2, seconds=0.5, warmup_s=12.0,
        vehicle_lidar=dataclasses.replace(base.vehicle_lidar, beams=16, azimuth_res_deg=0.5),
        infrastructure_lidar=dataclasses.replace(base.infrastructure_lidar, beams=24, azimuth_res_deg=0.3),
    )
    return cfg.replace(**changes)


def _write(tmp_path, cfg: SimConfig):
    seqs = [simulate_sequence(cfg, i, i * cfg.frames_per_sequence, INFRA_FRAME_ID_BASE + i * cfg.frames_per_sequence)
            for i in range(cfg.sequences)]
    writer = SPDWriter(tmp_path)
    for s in seqs:
        writer.add_sequence(s.record)
    writer.finish(DatasetSplit(train=[s.record.sequence_id for s in seqs]))
    return seqs, SPDDataset(tmp_path)


def test_determinism_for_a_seed():
    cfg = tiny(sequences=1)
    a = simulate_sequence(cfg, 0, 0, INFRA_FRAME_ID_BASE)
    b = simulate_sequence(cfg, 0, 0, INFRA_FRAME_ID_BASE)
    for fa, fb in zip(a.record.vehicle_frames + a.record.infrastructure_frames,
                      b.record.vehicle_frames + b.record.infrastructure_frames):
        assert np.array_equal(fa.points, fb.points)
        assert np.array_equal(fa.T_world_from_ego, fb.T_world_from_ego)
        assert np.array_equal(fa.labels.boxes.center, fb.labels.boxes.center)
        assert list(fa.labels.track_id) == list(fb.labels.track_id)
    for pa, pb in zip(a.record.pairs, b.record.pairs):
        assert pa.system_error_offset == pb.system_error_offset
        assert list(pa.labels.from_side) == list(pb.labels.from_side)
    c = simulate_sequence(cfg.replace(seed=1), 0, 0, INFRA_FRAME_ID_BASE)
    assert not np.array_equal(c.record.vehicle_frames[0].points[:100], a.record.vehicle_frames[0].points[:100])


def test_error_magnitudes_do_not_change_the_scene():
    """Zeroing calibration error, localisation noise and phase keeps scene, motion and sensor noise."""
    a = simulate_sequence(tiny(sequences=1), 0, 0, INFRA_FRAME_ID_BASE)
    b = simulate_sequence(tiny(sequences=1, calib_error_m=0.0, calib_error_deg=0.0, localization_noise_m=0.0,
                               localization_noise_deg=0.0, system_error_noise_m=0.0), 0, 0, INFRA_FRAME_ID_BASE)
    assert np.array_equal(a.record.vehicle_frames[2].points, b.record.vehicle_frames[2].points)
    assert np.array_equal(a.record.infrastructure_frames[2].points, b.record.infrastructure_frames[2].points)
    assert not np.allclose(a.record.infrastructure_frames[2].T_world_from_ego,
                           b.record.infrastructure_frames[2].T_world_from_ego)
    assert np.allclose(b.record.infrastructure_frames[2].T_world_from_ego, b.truth.T_world_from_inf_true)


def test_infrastructure_clock_phase():
    cfg = tiny(sequences=3, infra_phase_max_s=0.06)
    phases = []
    for i in range(cfg.sequences):
        seq = simulate_sequence(cfg, i, 0, INFRA_FRAME_ID_BASE)
        lag = [v.timestamp - f.timestamp for v, f in zip(seq.record.vehicle_frames, seq.record.infrastructure_frames)]
        assert np.allclose(lag, seq.truth.infra_phase_s, atol=1e-6)  # constant within a sequence
        assert 0.0 <= seq.truth.infra_phase_s <= 0.06
        dt = np.diff([v.timestamp for v in seq.record.vehicle_frames])
        assert np.allclose(dt, 0.1, atol=1e-6)  # 10 Hz
        phases.append(seq.truth.infra_phase_s)
    assert len(set(np.round(phases, 6))) == 3  # differs between sequences
    seq = simulate_sequence(tiny(sequences=1, infra_phase_max_s=0.0), 0, 0, INFRA_FRAME_ID_BASE)
    assert all(v.timestamp == f.timestamp for v, f in zip(seq.record.vehicle_frames, seq.record.infrastructure_frames))


def _projected_errors(frame):
    """Median distance between inf labels moved into the vehicle frame and the GT, without / with offset."""
    T = frame.T_veh_from_inf
    T0 = T.copy()
    T0[0, 3] -= frame.system_error_offset[0]
    T0[1, 3] -= frame.system_error_offset[1]
    gt_pos = {str(t): i for i, t in enumerate(frame.gt.inf_track_id) if t != "-1"}
    lab = frame.infrastructure.labels
    with_off, without = [], []
    for T_, out in ((T, with_off), (T0, without)):
        moved = lab.boxes.transform(T_, "vehicle_lidar")
        for j, tid in enumerate(lab.track_id):
            if str(tid) in gt_pos:
                out.append(np.linalg.norm(moved.center[j, :2] - frame.gt.boxes.center[gt_pos[str(tid)], :2]))
    return float(np.median(without)), float(np.median(with_off)), len(with_off)


def test_round_trip_through_the_reader_with_calibration_error(tmp_path):
    cfg = tiny(sequences=2, infra_phase_max_s=0.0, localization_noise_m=0.0, localization_noise_deg=0.0,
               calib_error_m=1.5, calib_error_deg=0.3, system_error_fraction=0.8, system_error_noise_m=0.0)
    seqs, ds = _write(tmp_path, cfg)
    assert len(ds) == cfg.sequences * cfg.frames_per_sequence
    assert sorted(ds.sequences()) == ["0000", "0001"]
    for s in seqs:
        first = ds.sequences()[s.record.sequence_id][0]
        frame = ds[first]
        # the infrastructure frame is the gravity-aligned virtual LiDAR with an identity mount
        assert np.allclose(frame.infrastructure.T_ego_from_lidar, np.eye(4))
        R = frame.infrastructure.T_world_from_lidar[:3, :3]
        assert np.allclose(R[:, 2], [0, 0, 1], atol=1e-9)
        # its written pose differs from the truth by the planted error
        delta = invert(s.truth.T_world_from_inf_true) @ frame.infrastructure.T_world_from_lidar
        assert np.linalg.norm(frame.infrastructure.T_world_from_lidar[:2, 3] - s.truth.T_world_from_inf_true[:2, 3]) \
            == pytest.approx(np.linalg.norm(s.truth.calibration_error.translation_m), abs=1e-6)
        assert np.arctan2(delta[1, 0], delta[0, 0]) == pytest.approx(s.truth.calibration_error.yaw_rad, abs=1e-9)
        without, with_off, n = _projected_errors(frame)
        assert n >= 3
        assert without > 0.25  # the error is visible as a box offset
        assert with_off < 0.6 * without  # system_error_offset reduces it
        # the vehicle pose is written exactly without localisation noise
        assert np.allclose(frame.vehicle.T_world_from_lidar, s.truth.T_world_from_veh_lidar_true[0], atol=1e-6)


def test_zero_calibration_error_is_exact(tmp_path):
    cfg = tiny(sequences=1, infra_phase_max_s=0.0, localization_noise_m=0.0, localization_noise_deg=0.0,
               calib_error_m=0.0, calib_error_deg=0.0, system_error_noise_m=0.0)
    _, ds = _write(tmp_path, cfg)
    frame = ds[2]
    without, with_off, n = _projected_errors(frame)
    assert n >= 3 and without < 1e-3 and with_off < 1e-3
    assert frame.system_error_offset == pytest.approx((0.0, 0.0), abs=1e-9)
    # the infrastructure points land on the vehicle's GT boxes too
    pts = transform_points(frame.T_veh_from_inf, frame.infrastructure.points)
    b = frame.gt.boxes
    grown = Boxes3D(b.center, b.size + 0.2, b.yaw, None, b.frame)  # surface hits carry 2 cm range noise
    inside = grown.contains_points(pts)
    seen_by_inf = np.array([s in ("inf", "veh_inf") for s in frame.gt.from_side])
    assert (inside[seen_by_inf].sum(axis=1) >= 5).all()


def test_cooperative_gt_consistent_with_side_labels(tmp_path):
    cfg = tiny(sequences=1)
    seqs, _ = _write(tmp_path, cfg)
    rec = seqs[0].record
    for vf, inf, pair in zip(rec.vehicle_frames, rec.infrastructure_frames, rec.pairs):
        coop = pair.labels
        v_ids, i_ids = set(vf.labels.track_id), set(inf.labels.track_id)
        for fs, vt, it in zip(coop.from_side, coop.veh_track_id, coop.inf_track_id):
            assert (vt != "-1") == ("veh" in fs) and (it != "-1") == ("inf" in fs)
            assert vt == "-1" or vt in v_ids
            assert it == "-1" or it in i_ids
        assert len(coop) >= len(vf.labels)  # every vehicle label is in the union
        assert len(set(coop.track_id)) == len(coop)
    # cooperative track ids stable over the sequence: one id per veh track id
    seen = {}
    for pair in rec.pairs:
        for tid, vt in zip(pair.labels.track_id, pair.labels.veh_track_id):
            if vt != "-1":
                assert seen.setdefault(vt, tid) == tid


def test_default_sensor_statistics_are_sane():
    cfg = SimConfig(sequences=1, seconds=0.5, warmup_s=20.0)
    seq = simulate_sequence(cfg, 0, 0, INFRA_FRAME_ID_BASE)
    assert 20000 < np.mean(seq.vehicle_points) < 70000
    assert 20000 < np.mean(seq.infrastructure_points) < 90000
    assert 5 <= np.mean(seq.cooperative_objects) <= 120
    total = sum(seq.from_side_counts.values())
    assert seq.from_side_counts["veh_inf"] > 0 and seq.from_side_counts["veh"] > 0
    assert seq.from_side_counts["inf"] / total < 0.9
    pts = seq.record.vehicle_frames[0].points
    assert np.linalg.norm(pts[:, :3], axis=1).max() <= cfg.vehicle_lidar.max_range_m + 0.5
    assert pts[:, 3].min() >= 0 and pts[:, 3].max() <= 255
    # both clouds and their labels sit inside the model's height ranges (LET-VIC: z in [-5, 3] m)
    from letvic.models.config import INFRASTRUCTURE_RANGE, VEHICLE_RANGE

    for frame, rng_ in ((seq.record.vehicle_frames[0], VEHICLE_RANGE), (seq.record.infrastructure_frames[0],
                                                                         INFRASTRUCTURE_RANGE)):
        z = frame.points[:, 2]
        assert ((z >= rng_[2]) & (z <= rng_[5])).mean() > 0.95
        assert (np.abs(frame.labels.boxes.center[:, 2]) < 4).all()
    inf = seq.record.infrastructure_frames[0]
    assert np.median(inf.points[:, 2]) == pytest.approx(-cfg.virtual_lidar_height_m, abs=0.3)  # mostly ground


def test_simulate_writes_a_dataset_and_summary(tmp_path):
    summary = simulate(tmp_path / "root", tiny(sequences=3), progress=False)
    assert summary.sequences == 3 and summary.frames == 15
    assert len(summary.split.train) + len(summary.split.val) + len(summary.split.test) == 3
    assert summary.vehicle_points_per_frame > 1000
    assert 0.99 < summary.share_only_infrastructure + summary.share_only_vehicle + summary.share_both < 1.01
    assert "only by infrastructure" in summary.format()
    assert len(SPDDataset(tmp_path / "root", split="train")) == 5 * len(summary.split.train)
    import json

    from letvic.sim.simulate import PROVENANCE_FILE

    prov = json.loads((tmp_path / "root" / PROVENANCE_FILE).read_text())
    assert prov["config"]["sequences"] == 3 and prov["config"]["vehicle_lidar"]["beams"] == 16
    assert prov["summary"]["frames"] == 15


def test_extra_train_sequences_keep_the_preset_scenes_and_split(tmp_path):
    """The extra sequences all go to train; the first ``sequences`` keep their files and their split."""
    import json

    base = simulate(tmp_path / "base", tiny(sequences=3), progress=False)
    more = simulate(tmp_path / "more", tiny(sequences=3, extra_train_sequences=2), progress=False)
    assert more.sequences == 5 and more.frames == 25
    assert more.split.val == base.split.val and more.split.test == base.split.test
    assert set(more.split.train) == set(base.split.train) | {"0003", "0004"}
    split_file = json.loads((tmp_path / "more" / "cooperative-split-data-spd.json").read_text())
    assert sorted(split_file["batch_split"]["train"]) == sorted(more.split.train)
    a, b = SPDDataset(tmp_path / "base"), SPDDataset(tmp_path / "more")
    assert len(b) == len(a) + 10
    for i in range(len(a)):  # the same scenes: same points and boxes (one machine, one run: exact)
        fa, fb = a.get(i), b.get(i)
        assert fa.frame_id == fb.frame_id
        assert np.array_equal(fa.vehicle.points, fb.vehicle.points)
        assert np.array_equal(fa.gt.boxes.center, fb.gt.boxes.center)
    with pytest.raises(ConfigError, match="extra_train_sequences"):
        SimConfig(extra_train_sequences=-1)


def test_split_shares():
    split = make_split([f"{i:04d}" for i in range(20)], (0.6, 0.2, 0.2), seed=0)
    assert (len(split.train), len(split.val), len(split.test)) == (12, 4, 4)
    assert sorted(split.train + split.val + split.test) == [f"{i:04d}" for i in range(20)]
    split = make_split(["0000", "0001", "0002"], (0.6, 0.2, 0.2), seed=0)
    assert (len(split.train), len(split.val), len(split.test)) == (1, 1, 1)


def test_presets_and_validation():
    for name in PRESETS:
        cfg = preset(name)
        assert cfg.frames_per_sequence >= 10
    assert preset("sparse").frame_rate_hz == 5.0
    with pytest.raises(ConfigError, match="unknown simulator preset"):
        preset("nope")
    with pytest.raises(ConfigError, match="infra_phase_max_s"):
        SimConfig(infra_phase_max_s=0.2)
    with pytest.raises(ConfigError, match="calib_error_m"):
        SimConfig(calib_error_m=-1.0)


def test_simulate_command(tmp_path, capsys):
    from letvic.cli import main

    rc = main(["simulate", str(tmp_path / "out"), "--sequences", "1", "--seconds", "0.3", "--seed", "4",
               "--vehicle-beams", "16", "--infra-beams", "16", "--calib-error-m", "0", "--no-progress"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "points per frame" in out and "only by infrastructure" in out
    assert (tmp_path / "out" / "cooperative" / "data_info.json").is_file()
    rc = main(["simulate", str(tmp_path / "bad"), "--phase-max-ms", "500", "--no-progress"])
    assert rc == 1
    import argparse

    from letvic.commands.simulate import add_arguments, config_from_args

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    cfg = config_from_args(parser.parse_args(["out", "--preset", "benchmark", "--extra-train-sequences", "40"]))
    assert (cfg.sequences, cfg.extra_train_sequences) == (20, 40)


def test_inspect_shows_the_planted_error_and_the_offset_effect(tmp_path):
    """``letvic inspect``'s calibration check sees the planted error and the correction's effect."""
    from letvic.data.inspect import inspect_dataset

    planted = tiny(sequences=2, calib_error_m=1.5, calib_error_deg=0.3, system_error_fraction=0.8)
    simulate(tmp_path / "planted", planted, progress=False)
    clean = tiny(sequences=2, calib_error_m=0.0, calib_error_deg=0.0, system_error_noise_m=0.0,
                 localization_noise_m=0.0, localization_noise_deg=0.0)
    simulate(tmp_path / "clean", clean, progress=False)
    a = inspect_dataset(tmp_path / "planted").calibration
    b = inspect_dataset(tmp_path / "clean").calibration
    assert a.matched_objects > 10 and b.matched_objects > 10
    assert a.median_distance_without_offset > 0.4
    assert a.median_distance_with_offset < 0.7 * a.median_distance_without_offset
    # without calibration error only the motion during the infrastructure phase (<= 60 ms) remains
    assert b.median_distance_without_offset < 0.25
    assert b.median_distance_with_offset == pytest.approx(b.median_distance_without_offset, abs=1e-6)


def test_roadside_placement_gives_less_cooperation(tmp_path):
    from letvic.sim.world import build_intersection

    world = build_intersection(np.random.default_rng(0), (2, 3), 3.0, (0, 1), (1, 2), infra_roadside_m=25.0)
    p = world.infra_position[:2]
    heading = np.array([np.cos(world.infra_yaw), np.sin(world.infra_yaw)])
    arm = np.zeros(2)
    arm[np.argmax(np.abs(p))] = np.sign(p[np.argmax(np.abs(p))])
    assert np.abs(p).max() == pytest.approx(25.0)
    assert heading @ arm > 0.95  # looks outwards, along the arm
    corner = tiny(sequences=6, seconds=1.0)
    sparse = corner.replace(infra_roadside_m=25.0)
    a = simulate(tmp_path / "corner", corner, progress=False)
    b = simulate(tmp_path / "sparse", sparse, progress=False)
    assert a.share_cooperative_frames > 0.8
    assert b.share_cooperative_frames < a.share_cooperative_frames - 0.2


@pytest.mark.slow
def test_demo_preset_end_to_end(tmp_path):
    """The full demo preset: written, readable, statistics within sane bounds (about 10-30 s)."""
    summary = simulate(tmp_path / "demo", preset("demo"), progress=False)
    assert summary.frames == 180
    assert 30000 < summary.vehicle_points_per_frame < 60000
    assert 30000 < summary.infrastructure_points_per_frame < 80000
    assert 15 < summary.objects_per_frame < 80
    assert 0.05 < summary.share_only_infrastructure < 0.5
    assert 0.05 < summary.share_only_vehicle < 0.6
    assert summary.share_cooperative_frames > 0.6
    assert len(SPDDataset(tmp_path / "demo")) == 180


def test_dropped_infrastructure_frames_fall_back_to_vehicle_only(tmp_path):
    cfg = tiny(sequences=1, seconds=1.0, infra_drop_rate=0.4)
    seqs, ds = _write(tmp_path, cfg)
    dropped = seqs[0].truth.dropped_infrastructure_frames
    assert 0 < len(dropped) < cfg.frames_per_sequence
    assert len(ds) == cfg.frames_per_sequence  # every vehicle frame stays a cooperative entry
    frames = [ds[i] for i in range(len(ds))]
    assert sum(f.infrastructure is None for f in frames) == len(dropped)
    assert ds.stats.missing_infrastructure_frames == len(dropped)
    # dropping frames changes nothing else: the written frames equal those of the loss-free run
    full = simulate_sequence(cfg.replace(infra_drop_rate=0.0), 0, 0, INFRA_FRAME_ID_BASE)
    kept = {f.frame_id: f for f in seqs[0].record.infrastructure_frames}
    for f in full.record.infrastructure_frames:
        assert (f.frame_id in kept) != (f.frame_id in dropped)
        if f.frame_id in kept:
            assert np.array_equal(f.points, kept[f.frame_id].points)
