#!/usr/bin/env python
"""Simulated frame pairs per second at the default beam counts (target >= 10 pairs/s on 2 cores).

Times, for one sequence of the chosen preset: the traffic integration, the vehicle and the
infrastructure ray casts per sweep, the whole ``simulate_sequence`` (world + traffic + both sweeps +
labels per pair), and ``simulate`` end to end including the SPD writing (binary PCD) into a
temporary folder. Prints points per sweep so that the speed can be read against the density.

Usage: ``python benchmarks/bench_simulator.py [--preset demo] [--seconds 6] [--repeats 2]``
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from letvic.sim.config import PRESETS, preset  # noqa: E402
from letvic.sim.simulate import INFRA_FRAME_ID_BASE, simulate, simulate_sequence  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=PRESETS, default="demo")
    parser.add_argument("--seconds", type=float, default=6.0, help="length of the timed sequence")
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    cfg = preset(args.preset).replace(sequences=1, seconds=args.seconds)
    n = cfg.frames_per_sequence
    print(f"preset {args.preset}: vehicle {cfg.vehicle_lidar.beams} beams x {360 / cfg.vehicle_lidar.azimuth_res_deg:.0f} "
          f"columns, infrastructure {cfg.infrastructure_lidar.beams} beams x "
          f"{cfg.infrastructure_lidar.azimuth_fov_deg / cfg.infrastructure_lidar.azimuth_res_deg:.0f} columns, "
          f"{n} pairs per sequence")

    # stage timings with the library's own pieces
    import letvic.sim.simulate as sim_mod

    stage = {"traffic": 0.0, "cast_vehicle": 0.0, "cast_infrastructure": 0.0}
    calls = {"cast_vehicle": 0, "cast_infrastructure": 0}
    orig_traffic, orig_cast = sim_mod.simulate_traffic, sim_mod._cast_in

    def timed_traffic(*a, **k):
        t = time.perf_counter()
        out = orig_traffic(*a, **k)
        stage["traffic"] += time.perf_counter() - t
        return out

    def timed_cast(grid, *a, **k):
        t = time.perf_counter()
        out = orig_cast(grid, *a, **k)
        key = "cast_vehicle" if grid.full_circle else "cast_infrastructure"
        stage[key] += time.perf_counter() - t
        calls[key] += 1
        return out

    sim_mod.simulate_traffic, sim_mod._cast_in = timed_traffic, timed_cast
    best = np.inf
    seq = None
    for r in range(args.repeats):
        t = time.perf_counter()
        seq = simulate_sequence(cfg, r, 0, INFRA_FRAME_ID_BASE)
        best = min(best, time.perf_counter() - t)
    sim_mod.simulate_traffic, sim_mod._cast_in = orig_traffic, orig_cast
    reps = max(args.repeats, 1)
    print(f"traffic integration:      {1000 * stage['traffic'] / reps:8.1f} ms per sequence")
    print(f"vehicle ray cast:         {1000 * stage['cast_vehicle'] / max(calls['cast_vehicle'], 1):8.1f} ms per sweep")
    print(f"infrastructure ray cast:  {1000 * stage['cast_infrastructure'] / max(calls['cast_infrastructure'], 1):8.1f} ms per sweep")
    print(f"points per sweep:         vehicle {np.mean(seq.vehicle_points):.0f}, "
          f"infrastructure {np.mean(seq.infrastructure_points):.0f}; "
          f"cooperative objects per frame {np.mean(seq.cooperative_objects):.1f}")
    print(f"simulate_sequence:        {n / best:8.1f} frame pairs / s (best of {args.repeats}, no writing)")
    with tempfile.TemporaryDirectory() as tmp:
        summary = simulate(tmp, cfg, progress=False)
    print(f"simulate + SPD writing:   {summary.pairs_per_second:8.1f} frame pairs / s (target >= 10)")


if __name__ == "__main__":
    main()
