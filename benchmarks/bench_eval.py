"""Evaluation time on a generated validation split of V2X-Seq-SPD size.

Generates, in memory, 3316 cooperative frames in 21 sequences (the SPD val split) with ~30 GT boxes
per frame (cars, pedestrians, bicycles, traffic cones on persistent tracks) and ~50 predicted boxes
per frame (noisy detections of most GT boxes with occasional id switches, plus short false-positive
tracks), then times: GT building, results conversion, results file write + validating read, and the
evaluation (detection + tracking metrics by the nuscenes-devkit algorithm layer, in one pool of
``--workers`` processes, as ``letvic evaluate`` runs it; ``--separate`` also times the two
separate calls). Target: <= 5 minutes on 2 cores.

    python benchmarks/bench_eval.py                 # SPD size
    python benchmarks/bench_eval.py --frames 400    # quicker
"""

from __future__ import annotations

import argparse
import heapq
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from letvic.eval import devkit
from letvic.data.structures import AgentFrame, AgentRole, CooperativeFrame, ObjectLabels
from letvic.eval.ground_truth import build_ground_truth
from letvic.eval.metrics import evaluate, evaluate_detection, evaluate_tracking
from letvic.eval.protocol import SPD_NUSCENES_V1
from letvic.eval.results import FramePredictions, read_results, results_from_predictions, write_results
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import invert, make_transform, rotation_z

CLASSES = ("car", "pedestrian", "bicycle", "traffic_cone")
CLASS_P = (0.6, 0.2, 0.15, 0.05)
SIZES = {"car": (4.5, 1.9, 1.6), "pedestrian": (0.6, 0.6, 1.7), "bicycle": (1.8, 0.6, 1.5), "traffic_cone": (0.4, 0.4, 0.7)}
SPEED = {"car": 1.0, "pedestrian": 0.12, "bicycle": 0.4, "traffic_cone": 0.0}  # metres per frame
DT = 0.1
T_EGO_FROM_LIDAR = make_transform(rotation_z(0.01), [1.0, 0.0, 1.9])


def generate(frames: int, sequences: int, gt_per_frame: int, pred_per_frame: int, seed: int):
    """(cooperative frames, frame predictions) of a synthetic split."""
    rng = np.random.default_rng(seed)
    lengths = np.full(sequences, frames // sequences)
    lengths[: frames % sequences] += 1
    coop, preds = [], []
    frame_no = 0
    for s, n in enumerate(lengths):
        seq = f"{s:04d}"
        heading = rng.uniform(-np.pi, np.pi)
        origin = np.array([rng.uniform(-1e4, 1e4), rng.uniform(-1e4, 1e4), 20.0])
        ego_step = 0.5 * np.array([np.cos(heading), np.sin(heading), 0.0])
        # Tracks: alive over [start, end), about gt_per_frame alive at any time.
        life = rng.integers(40, max(41, n), size=4 * gt_per_frame)
        start = rng.integers(-30, n, size=life.shape[0])
        alive_mean = np.mean([np.sum((start <= k) & (start + life > k)) for k in range(0, n, 10)])
        keep = max(1, int(round(life.shape[0] * gt_per_frame / max(alive_mean, 1))))
        life, start = np.tile(life, 2)[:keep], np.tile(start, 2)[:keep]
        m = life.shape[0]
        cls = rng.choice(len(CLASSES), size=m, p=CLASS_P)
        yaw = rng.uniform(-np.pi, np.pi, m)
        speed = np.array([SPEED[CLASSES[c]] for c in cls]) * rng.uniform(0.5, 1.5, m)
        mid = rng.integers(0, n, m)
        offset = np.stack([rng.uniform(-45, 45, m), rng.uniform(-45, 45, m)], 1)
        velocity = np.stack([np.cos(yaw), np.sin(yaw)], 1) * speed[:, None]
        anchor = origin[:2] + ego_step[:2] * mid[:, None] + offset - velocity * mid[:, None]
        pred_id = np.array([f"t{s}-{j}" for j in range(m)], dtype=object)
        # 3 % of the tracks change id (for good) somewhere inside their life
        switch_at = np.where(rng.random(m) < 0.03, start + (life * rng.uniform(0.2, 0.8, m)).astype(int), -1)
        n_fp_tracks = max(0, pred_per_frame - int(0.85 * gt_per_frame))
        fp_state: list[tuple[str, int, np.ndarray, int]] = []
        for k in range(n):
            T_world_from_ego = make_transform(rotation_z(heading), origin + ego_step * k)
            T_world_from_lidar = T_world_from_ego @ T_EGO_FROM_LIDAR
            T_lidar_from_world = invert(T_world_from_lidar)
            alive = np.nonzero((start <= k) & (start + life > k))[0]
            centers = np.concatenate([anchor[alive] + velocity[alive] * k, np.full((alive.size, 1), 20.8)], 1)
            names = [CLASSES[c] for c in cls[alive]]
            sizes = np.array([SIZES[c] for c in names]).reshape(-1, 3)
            world = Boxes3D(centers.reshape(-1, 3), sizes, yaw[alive], frame="world")
            gt = ObjectLabels(world.transform(T_lidar_from_world, "vehicle_lidar"), class_name=names,
                              track_id=[f"{s:02d}{j:05d}" for j in alive])
            vehicle = AgentFrame(AgentRole.VEHICLE, f"{frame_no:06d}", seq, 1.6e9 + s * 1000 + k * DT,
                                 np.zeros((0, 4), np.float32), T_world_from_ego, T_EGO_FROM_LIDAR)
            coop.append(CooperativeFrame(vehicle, None, None, 0.0, gt))

            # predictions: 85 % of the GT, 0.3 m noise, per-track base score, some id switches
            det = alive[rng.random(alive.size) < 0.85]
            pc = np.concatenate([anchor[det] + velocity[det] * k, np.full((det.size, 1), 20.8)], 1)
            pc[:, :2] += rng.normal(0, 0.3, (det.size, 2))
            ids = [pred_id[j] + ("b" if 0 <= switch_at[j] <= k else "") for j in det]
            p_names = [CLASSES[c] for c in cls[det]]
            p_scores = list(np.clip(0.55 + 0.1 * rng.standard_normal(det.size), 0.05, 1.0))
            p_vel = velocity[det] / DT
            # false-positive tracks of 5 frames
            fp_state = [f for f in fp_state if f[3] > k]
            while len(fp_state) < n_fp_tracks:
                xy = origin[:2] + ego_step[:2] * k + rng.uniform(-45, 45, 2)
                fp_state.append((f"fp{s}-{k}-{len(fp_state)}-{rng.integers(1 << 30)}",
                                 int(rng.choice(len(CLASSES), p=CLASS_P)), xy, k + 5))
            for tid, c, xy, _ in fp_state:
                pc = np.vstack([pc, [xy[0], xy[1], 20.8]])
                ids.append(tid)
                p_names.append(CLASSES[c])
                p_scores.append(float(np.clip(0.3 + 0.1 * rng.standard_normal(), 0.05, 1.0)))
                p_vel = np.vstack([p_vel, [0.0, 0.0]])
            p_sizes = np.array([SIZES[c] for c in p_names]).reshape(-1, 3)
            p_yaw = np.concatenate([yaw[det], np.zeros(len(fp_state))])
            p_world = Boxes3D(pc.reshape(-1, 3), p_sizes, p_yaw, p_vel.reshape(-1, 2), frame="world")
            preds.append(FramePredictions(
                f"{frame_no:06d}", p_world.transform(T_lidar_from_world, "vehicle_lidar"), p_names, p_scores,
                T_world_from_lidar, track_id=ids,
            ))
            frame_no += 1
    return coop, preds


JOB_LOG = Path(tempfile.gettempdir()) / f"bench_eval_jobs_{os.getpid()}.tsv"
_run_job = devkit._job


def timed_job(job: tuple):
    """The adapter's job, with its CPU time logged (workers are forked: a file collects them)."""
    t = time.process_time()
    out = _run_job(job)
    with open(JOB_LOG, "a") as f:
        f.write(f"{'/'.join(map(str, job))}\t{time.process_time() - t:.3f}\n")
    return out


def two_core_estimate(job_cpu: list[tuple[str, float]], workers: int) -> float:
    """Wall time of the jobs on ``workers`` otherwise idle cores, longest job first (as the adapter
    submits them: the tracking classes, biggest first, then the short detection jobs)."""
    free = [0.0] * workers
    for _, cpu in sorted(job_cpu, key=lambda j: -j[1]):
        heapq.heapreplace(free, free[0] + cpu)
    return max(free)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=3316)
    ap.add_argument("--sequences", type=int, default=21)
    ap.add_argument("--gt", type=int, default=30, help="GT boxes per frame (about)")
    ap.add_argument("--pred", type=int, default=50, help="predicted boxes per frame (about)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2, help="processes for the devkit's accumulations")
    ap.add_argument("--separate", action="store_true",
                    help="also time evaluate_detection and evaluate_tracking one after the other")
    args = ap.parse_args()

    t = time.perf_counter()
    coop, preds = generate(args.frames, args.sequences, args.gt, args.pred, args.seed)
    t_gen = time.perf_counter() - t
    t = time.perf_counter()
    gt = build_ground_truth(coop)
    t_gt = time.perf_counter() - t
    t = time.perf_counter()
    results = results_from_predictions(preds, "tracking")
    t_res = time.perf_counter() - t
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        path = write_results(Path(d) / "tracking.json", results)
        size_mb = path.stat().st_size / 1e6
        results = read_results(path, known_tokens=gt.sample_tokens)
        t_io = time.perf_counter() - t
    n_gt, n_pred = gt.num_boxes, results.num_boxes
    print(f"split: {len(gt)} frames, {len(gt.sequences())} sequences, {n_gt} GT boxes "
          f"({n_gt / len(gt):.1f}/frame), {n_pred} predicted boxes ({n_pred / len(gt):.1f}/frame)")
    print(f"generate {t_gen:.1f} s | build GT {t_gt:.1f} s | results from predictions {t_res:.1f} s | "
          f"write + validated read {t_io:.1f} s ({size_mb:.0f} MB)")

    if args.separate:
        t = time.perf_counter()
        det = evaluate_detection(gt, results, SPD_NUSCENES_V1, classes=SPD_NUSCENES_V1.tracking_classes,
                                 workers=args.workers)
        t_det = time.perf_counter() - t
        t = time.perf_counter()
        trk = evaluate_tracking(gt, results, SPD_NUSCENES_V1, workers=args.workers)
        t_trk = time.perf_counter() - t
        print(f"separate calls ({args.workers} workers): detection {t_det:.1f} s + tracking {t_trk:.1f} s "
              f"= {t_det + t_trk:.1f} s")
    devkit._job = timed_job  # looked up by devkit.run at call time
    JOB_LOG.unlink(missing_ok=True)
    t, cpu0 = time.perf_counter(), os.times()
    det, trk = evaluate(gt, results, SPD_NUSCENES_V1, workers=args.workers)
    total, cpu1 = time.perf_counter() - t, os.times()
    devkit._job = _run_job
    jobs = [(line.split("\t")[0], float(line.split("\t")[1])) for line in JOB_LOG.read_text().splitlines()]
    JOB_LOG.unlink(missing_ok=True)
    job_cpu = sum(c for _, c in jobs)
    parent_cpu = (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system) - (job_cpu if args.workers <= 1 else 0.0)
    print("CPU per job: " + ", ".join(f"{name} {c:.1f} s" for name, c in jobs))
    estimate = parent_cpu + two_core_estimate(jobs, max(1, args.workers))
    print(f"CPU: {parent_cpu:.1f} s in the parent (boxes, tracks, aggregation) + {job_cpu:.1f} s in the jobs; "
          f"on {max(1, args.workers)} idle cores that is about {estimate:.1f} s = {estimate / 60:.2f} min")
    print(f"detection: mAP {det.mAP:.3f}  " + "  ".join(f"{c} {m.ap:.3f}" for c, m in det.per_class.items()))
    print(f"tracking:  AMOTA {trk.mean.amota:.3f}  AMOTP {trk.mean.amotp:.3f}  MOTA {trk.mean.mota:.3f}  "
          f"IDS {trk.mean.ids:.0f}")
    print(f"evaluation (detection + tracking, one pool of {args.workers} workers, the CLI's path): "
          f"{total:.1f} s = {total / 60:.2f} min (target <= 5 min): {'OK' if total <= 300 else 'OVER'}")


if __name__ == "__main__":
    main()
