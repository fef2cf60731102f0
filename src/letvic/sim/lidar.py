"""Vectorised LiDAR ray casting: ground plane, oriented boxes and vertical cylinders; first hit wins.

A sensor is a regular grid of rays (beams x azimuth columns) in its own frame, possibly pitched
down. Casting happens in the sensor's *level* frame (origin at the sensor, z up, x the sensor heading
projected on the ground): there the ground is the plane z = -height, boxes only have a yaw and
cylinders are vertical. For the vehicle the level frame is the LiDAR frame; for the infrastructure it
is SPD's gravity-aligned "virtual LiDAR" frame, in which the points are written.

Speed comes from windowing: each object is tested only against the rays inside a conservative
(azimuth, elevation) window of the grid computed from its corners, so a sweep costs one pass of the
ground plus a small slab test per object. Occlusion emerges from a depth buffer (nearest hit wins).
Range noise, random drop-out and an intensity model (material reflectivity x incidence x range
fall-off) are applied to the surviving returns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from letvic.sim.config import LidarConfig

GROUND_ID = -1
NO_HIT = -2
GROUND_REFLECTIVITY = 0.12


def rotation_y(angle: float) -> np.ndarray:
    """(3, 3) rotation about +y; a positive angle turns +x towards -z (pitching the sensor down)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@dataclass(frozen=True)
class RayGrid:
    """The rays of one LiDAR.

    Attributes:
        config: the sensor description.
        elevation: (B,) beam elevations in the sensor frame, ascending (radians).
        azimuth: (A,) column azimuths in the sensor frame, ascending (radians).
        dirs: (B, A, 3) float64 unit ray directions in the level frame.
        R_level_from_sensor: (3, 3) the sensor's pitch.
        height_m: sensor height above the ground (metres).
    """

    config: LidarConfig
    elevation: np.ndarray
    azimuth: np.ndarray
    dirs: np.ndarray
    R_level_from_sensor: np.ndarray
    height_m: float

    @classmethod
    def build(cls, config: LidarConfig, height_m: float | None = None, pitch_deg: float | None = None) -> RayGrid:
        """Rays for ``config``; ``height_m`` / ``pitch_deg`` override the configured mount (per sequence)."""
        el = np.deg2rad(np.linspace(config.elevation_min_deg, config.elevation_max_deg, config.beams))
        res = np.deg2rad(config.azimuth_res_deg)
        if config.azimuth_fov_deg >= 360.0:
            n = int(round(2 * np.pi / res))
            az = -np.pi + res * np.arange(n)
        else:
            half = np.deg2rad(config.azimuth_fov_deg) / 2
            n = int(np.floor(2 * half / res)) + 1
            az = -half + res * np.arange(n)
        ce, se = np.cos(el)[:, None], np.sin(el)[:, None]
        d_sensor = np.stack([ce * np.cos(az)[None], ce * np.sin(az)[None], np.broadcast_to(se, (len(el), len(az)))], -1)
        pitch = np.deg2rad(config.pitch_deg if pitch_deg is None else pitch_deg)
        R = rotation_y(pitch)
        return cls(config, el, az, d_sensor @ R.T, R, float(config.height_m if height_m is None else height_m))

    @property
    def full_circle(self) -> bool:
        return self.config.azimuth_fov_deg >= 360.0

    @property
    def num_rays(self) -> int:
        return self.dirs.shape[0] * self.dirs.shape[1]


@dataclass
class Sweep:
    """The returns of one sweep in the level frame.

    Attributes:
        points: (P, 4) float32 x, y, z (metres) and intensity (0-255).
        hit_id: (P,) int64: index of the object hit (boxes first, then cylinders); -1 for the ground.
        box_points: (N,) int64 returns on each box (after drop-out).
        box_unoccluded: (N,) int64 rays that would hit each box if nothing else were there.
        box_truncated: (N,) bool: the box reaches out of the horizontal field of view.
    """

    points: np.ndarray
    hit_id: np.ndarray
    box_points: np.ndarray
    box_unoccluded: np.ndarray
    box_truncated: np.ndarray


def _index_range(lo: float, hi: float, start: float, step: float, n: int, wrap: bool) -> tuple[list[tuple[int, int]], bool]:
    """Column / row slices covering [lo, hi] on the grid ``start + step * k``; (slices, clipped)."""
    i0 = int(np.floor((lo - start) / step))
    i1 = int(np.ceil((hi - start) / step)) + 1
    if wrap:
        if i1 - i0 >= n:
            return [(0, n)], False
        a, b = i0 % n, i1 % n
        if a < b:
            return [(a, b)], False
        return [(a, n), (0, b)] if b > 0 else [(a, n)], False
    clipped = i0 < 0 or i1 > n
    i0, i1 = max(i0, 0), min(i1, n)
    return ([(i0, i1)] if i1 > i0 else []), clipped


def _window(grid: RayGrid, corners_level: np.ndarray) -> tuple[list[tuple[int, int]], list[tuple[int, int]], bool]:
    """Conservative (row slices, column slices, truncated) of the rays that can hit a convex object.

    Args:
        corners_level: (8, 3) corners of the object's bounding box in the level frame.
    """
    c = corners_level @ grid.R_level_from_sensor  # to the sensor frame (R^T applied row-wise)
    center = c.mean(axis=0)
    rho_c = float(np.hypot(center[0], center[1]))
    r_xy = float(np.max(np.hypot(c[:, 0] - center[0], c[:, 1] - center[1])))
    az_step = grid.azimuth[1] - grid.azimuth[0] if len(grid.azimuth) > 1 else 1.0
    el_step = grid.elevation[1] - grid.elevation[0] if len(grid.elevation) > 1 else 1.0
    if rho_c <= r_xy + 1e-6:  # the sensor's vertical axis may pass through the object: all azimuths
        lo_az, hi_az = grid.azimuth[0] - az_step, grid.azimuth[-1] + az_step
        rho_min = 1e-3
    else:
        az_c = np.arctan2(center[1], center[0])
        rel = (np.arctan2(c[:, 1], c[:, 0]) - az_c + np.pi) % (2 * np.pi) - np.pi
        lo_az, hi_az = az_c + rel.min(), az_c + rel.max()
        rho_min = rho_c - r_xy
    rho_max = rho_c + r_xy
    zmin, zmax = float(c[:, 2].min()), float(c[:, 2].max())
    el_hi = np.arctan2(zmax, rho_min if zmax > 0 else rho_max)
    el_lo = np.arctan2(zmin, rho_max if zmin > 0 else rho_min)
    rows, _ = _index_range(el_lo, el_hi, grid.elevation[0], el_step, len(grid.elevation), wrap=False)
    cols, clipped = _index_range(lo_az, hi_az, grid.azimuth[0], az_step, len(grid.azimuth), wrap=grid.full_circle)
    return rows, cols, clipped


def _box_corners(center: np.ndarray, size: np.ndarray, yaw: float) -> np.ndarray:
    sx, sy, sz = size / 2
    local = np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)])
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return local @ R.T + center


def _hit_box(d: np.ndarray, center: np.ndarray, half: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Slab test of rays from the origin with directions ``d`` (..., 3) against one yawed box.

    Returns (t (...,) entry distance in metres, inf where missed; cos (...,) |cos| of the incidence).
    """
    c, s = np.cos(yaw), np.sin(yaw)
    dx = c * d[..., 0] + s * d[..., 1]
    dy = -s * d[..., 0] + c * d[..., 1]
    dz = d[..., 2]
    ox = -(c * center[0] + s * center[1])
    oy = -(-s * center[0] + c * center[1])
    oz = -center[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        ix, iy, iz = 1.0 / dx, 1.0 / dy, 1.0 / dz
        ax, bx = (-half[0] - ox) * ix, (half[0] - ox) * ix
        ay, by = (-half[1] - oy) * iy, (half[1] - oy) * iy
        az, bz = (-half[2] - oz) * iz, (half[2] - oz) * iz
        nx, ny, nz = np.minimum(ax, bx), np.minimum(ay, by), np.minimum(az, bz)
        tnear = np.maximum(np.maximum(nx, ny), nz)
        tfar = np.minimum(np.minimum(np.maximum(ax, bx), np.maximum(ay, by)), np.maximum(az, bz))
        hit = (tnear <= tfar) & (tnear > 0)
    cos = np.where((nx >= ny) & (nx >= nz), np.abs(dx), np.where(ny >= nz, np.abs(dy), np.abs(dz)))
    return np.where(hit, tnear, np.inf), cos


def _hit_cylinder(d: np.ndarray, cxy: np.ndarray, radius: float, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    """Rays from the origin against a vertical cylinder (side and top cap); (t, |cos incidence|)."""
    dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
    a = dx * dx + dy * dy
    b = -2.0 * (cxy[0] * dx + cxy[1] * dy)
    c0 = cxy[0] ** 2 + cxy[1] ** 2 - radius ** 2
    disc = b * b - 4 * a * c0
    with np.errstate(divide="ignore", invalid="ignore"):
        t_side = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2 * a)
        z = t_side * dz
        side_ok = (disc >= 0) & (t_side > 0) & (z >= z0) & (z <= z1)
        t_top = z1 / dz
        px, py = t_top * dx - cxy[0], t_top * dy - cxy[1]
        top_ok = (t_top > 0) & (px * px + py * py <= radius ** 2) & (dz < 0)
    t = np.where(side_ok, t_side, np.inf)
    t = np.where(top_ok & (t_top < t), t_top, t)
    nxp, nyp = t_side * dx - cxy[0], t_side * dy - cxy[1]
    cos_side = np.abs(nxp * dx + nyp * dy) / radius
    cos = np.where(top_ok & (t == t_top), np.abs(dz), cos_side)
    return t, np.clip(np.nan_to_num(cos), 0.0, 1.0)


def cast(grid: RayGrid, box_center: np.ndarray, box_size: np.ndarray, box_yaw: np.ndarray,
         box_reflectivity: np.ndarray, cyl_xy: np.ndarray, cyl_radius: np.ndarray, cyl_z0: np.ndarray,
         cyl_z1: np.ndarray, cyl_reflectivity: np.ndarray, rng: np.random.Generator) -> Sweep:
    """Cast one sweep; all geometry is given in the sensor's level frame.

    Args:
        grid: the sensor's rays.
        box_center: (N, 3) box centres (metres); box_size: (N, 3) l, w, h; box_yaw: (N,) radians;
            box_reflectivity: (N,) 0-1.
        cyl_xy: (M, 2) cylinder axes; cyl_radius: (M,); cyl_z0, cyl_z1: (M,) bottom / top (metres);
            cyl_reflectivity: (M,).
        rng: random generator for noise and drop-out.

    Returns:
        The ``Sweep`` (points in the level frame).
    """
    cfg = grid.config
    B, A = grid.dirs.shape[:2]
    dirs = grid.dirs
    dz = dirs[..., 2]
    with np.errstate(divide="ignore"):
        depth = np.where(dz < -1e-9, -grid.height_m / np.where(dz < -1e-9, dz, -1.0), np.inf)
    ident = np.where(np.isfinite(depth), GROUND_ID, NO_HIT).astype(np.int64)
    cosb = np.abs(dz).copy()
    n_box = len(box_center)
    unocc = np.zeros(n_box, dtype=np.int64)
    trunc = np.zeros(n_box, dtype=bool)
    max_r = cfg.max_range_m

    def update(rows, cols, t, oid):
        for r0, r1 in rows:
            for c0, c1 in cols:
                sl = (slice(r0, r1), slice(c0, c1))
                tt = t(sl)
                if tt is None:
                    continue
                tv, cv = tt
                closer = tv < depth[sl]
                if not closer.any():
                    continue
                depth[sl] = np.where(closer, tv, depth[sl])
                ident[sl] = np.where(closer, oid, ident[sl])
                cosb[sl] = np.where(closer, cv, cosb[sl])

    for i in range(n_box):
        center, size, yaw = box_center[i], box_size[i], float(box_yaw[i])
        if np.hypot(center[0], center[1]) - 0.5 * np.hypot(size[0], size[1]) > max_r:
            continue
        rows, cols, clipped = _window(grid, _box_corners(center, size, yaw))
        trunc[i] = clipped
        half = size / 2
        count = [0]

        def t_box(sl, center=center, half=half, yaw=yaw, count=count):
            t, cos = _hit_box(dirs[sl], center, half, yaw)
            count[0] += int(np.count_nonzero(t < max_r))
            return t, cos

        update(rows, cols, t_box, i)
        unocc[i] = count[0]

    for j in range(len(cyl_xy)):
        cxy, r = cyl_xy[j], float(cyl_radius[j])
        if np.hypot(cxy[0], cxy[1]) - r > max_r:
            continue
        corners = _box_corners(np.array([cxy[0], cxy[1], (cyl_z0[j] + cyl_z1[j]) / 2]),
                               np.array([2 * r, 2 * r, cyl_z1[j] - cyl_z0[j]]), 0.0)
        rows, cols, _ = _window(grid, corners)

        def t_cyl(sl, cxy=cxy, r=r, z0=float(cyl_z0[j]), z1=float(cyl_z1[j])):
            return _hit_cylinder(dirs[sl], cxy, r, z0, z1)

        update(rows, cols, t_cyl, n_box + j)

    keep = (depth < max_r) & (rng.random((B, A)) >= cfg.dropout)
    rng_noise = rng.standard_normal((B, A)) * cfg.range_noise_m
    t = depth[keep] + rng_noise[keep]
    xyz = dirs[keep] * t[:, None]
    ids = ident[keep]
    refl = np.concatenate([box_reflectivity, cyl_reflectivity, [GROUND_REFLECTIVITY]])[ids]  # -1 -> ground
    inten = 255.0 * refl * (0.3 + 0.7 * cosb[keep]) * (1.0 - 0.4 * t / max_r) + rng.normal(0.0, 2.0, len(t))
    points = np.concatenate([xyz, np.clip(inten, 0, 255)[:, None]], axis=1).astype(np.float32)
    box_points = np.bincount(ids[ids >= 0], minlength=n_box + len(cyl_xy))[:n_box].astype(np.int64)
    return Sweep(points, ids, box_points, unocc, trunc)
