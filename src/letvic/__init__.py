"""letvic: LET-VIC cooperative (vehicle + infrastructure) LiDAR detection and tracking in pure PyTorch.

Sub-packages:
    geometry   rigid transforms (4x4 ``T_<dst>_from_<src>``), 3-D boxes, BEV grids
    data       frame structures, the V2X-Seq-SPD reader / writer, PCD I/O, latency pairing
    sim        the built-in cooperative LiDAR simulator (writes V2X-Seq-SPD)
    eval       nuScenes-protocol detection and tracking metrics (nuscenes-devkit adapter)
    ops        numerically delicate kernels (multi-scale deformable attention)
    models     the LET-VIC / LET-V model
    engine     training, inference, checkpoints, distributed
    baselines  tracking-by-detection baselines (PointPillars + AB3DMOT)
"""

__version__ = "0.1.0"
