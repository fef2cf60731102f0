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

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from letvic.data.precision import fixed_points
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
        planar_sq: (B, A) squared ground-plane length of each direction (dx^2 + dy^2), for cylinders.
    """

    config: LidarConfig
    elevation: np.ndarray
    azimuth: np.ndarray
    dirs: np.ndarray
    R_level_from_sensor: np.ndarray
    height_m: float
    planar_sq: np.ndarray

    @classmethod
    def build(cls, config: LidarConfig, height_m: float | None = None, pitch_deg: float | None = None) -> RayGrid:
        """Rays for ``config``; ``height_m`` / ``pitch_deg`` override the configured mount (per sequence)."""
        el = np.deg2rad(np.asarray(config.elevations_deg()))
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
        dirs = d_sensor @ R.T
        return cls(config, el, az, dirs, R, float(config.height_m if height_m is None else height_m),
                   dirs[..., 0] ** 2 + dirs[..., 1] ** 2)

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


@dataclass(frozen=True)
class _Windows:
    """Per-object ray windows: rows [r0, r1) and columns [c0, c1) (c1 may exceed A on a full circle)."""

    r0: np.ndarray
    r1: np.ndarray
    c0: np.ndarray
    c1: np.ndarray
    clipped: np.ndarray
    empty: np.ndarray

    def slices(self, i: int, num_cols: int, wrap: bool) -> tuple[slice, list[slice]]:
        """The row slice and the (one or two) column slices of object ``i``."""
        rows = slice(int(self.r0[i]), int(self.r1[i]))
        c0, c1 = int(self.c0[i]), int(self.c1[i])
        if not wrap:
            return rows, [slice(c0, c1)]
        if c1 - c0 >= num_cols:
            return rows, [slice(0, num_cols)]
        a, b = c0 % num_cols, c1 % num_cols
        if a < b:
            return rows, [slice(a, b)]
        return rows, ([slice(a, num_cols), slice(0, b)] if b > 0 else [slice(a, num_cols)])


def _box_corners(center: np.ndarray, size: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(N, 8, 3) corners of N yawed boxes (centre (N, 3), size (N, 3), yaw (N,))."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    local = signs[None] * (np.asarray(size)[:, None, :] / 2)
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x = c * local[..., 0] - s * local[..., 1]
    y = s * local[..., 0] + c * local[..., 1]
    return np.stack([x, y, local[..., 2]], axis=-1) + np.asarray(center)[:, None, :]


def _windows(grid: RayGrid, corners_level: np.ndarray) -> _Windows:
    """Conservative ray windows of N convex objects given their bounding-box corners (N, 8, 3) (level frame).

    Azimuth: the extremes of a convex object that does not surround the sensor's vertical axis are at
    its corners. Elevation: bounded with the nearest / farthest horizontal distance of the object's
    bounding circle (corner elevations alone are not conservative).
    """
    A, B = len(grid.azimuth), len(grid.elevation)
    az_step = grid.azimuth[1] - grid.azimuth[0] if A > 1 else 1.0
    c = corners_level @ grid.R_level_from_sensor  # to the sensor frame (R^T applied row-wise)
    center = c.mean(axis=1)
    rho_c = np.hypot(center[:, 0], center[:, 1])
    r_xy = np.max(np.hypot(c[..., 0] - center[:, None, 0], c[..., 1] - center[:, None, 1]), axis=1)
    around = rho_c <= r_xy + 1e-6  # the sensor's vertical axis may pass through the object: all azimuths
    az_c = np.arctan2(center[:, 1], center[:, 0])
    rel = (np.arctan2(c[..., 1], c[..., 0]) - az_c[:, None] + np.pi) % (2 * np.pi) - np.pi
    lo_az = np.where(around, grid.azimuth[0] - az_step, az_c + rel.min(axis=1))
    hi_az = np.where(around, grid.azimuth[-1] + az_step, az_c + rel.max(axis=1))
    rho_min = np.where(around, 1e-3, rho_c - r_xy)
    rho_max = rho_c + r_xy
    zmin, zmax = c[..., 2].min(axis=1), c[..., 2].max(axis=1)
    el_hi = np.arctan2(zmax, np.where(zmax > 0, rho_min, rho_max))
    el_lo = np.arctan2(zmin, np.where(zmin > 0, rho_max, rho_min))
    # beams may be unevenly spaced: the rows whose elevation lies in [el_lo, el_hi], one extra each side
    r0 = np.clip(np.searchsorted(grid.elevation, el_lo, side="left") - 1, 0, B).astype(np.int64)
    r1 = np.clip(np.searchsorted(grid.elevation, el_hi, side="right") + 1, 0, B).astype(np.int64)
    c0 = np.floor((lo_az - grid.azimuth[0]) / az_step).astype(np.int64)
    c1 = (np.ceil((hi_az - grid.azimuth[0]) / az_step) + 1).astype(np.int64)
    if grid.full_circle:
        clipped = np.zeros(len(c0), dtype=bool)
    else:
        clipped = (c0 < 0) | (c1 > A)
        c0, c1 = np.clip(c0, 0, A), np.clip(c1, 0, A)
    too_far = rho_min > grid.config.max_range_m
    empty = (r1 <= r0) | (c1 <= c0) | too_far
    return _Windows(r0, r1, c0, c1, clipped & ~too_far, empty)


def _hit_box(d: np.ndarray, center: np.ndarray, half: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Slab test of rays from the origin with directions ``d`` (..., 3) against one yawed box.

    Call under ``np.errstate(divide="ignore", invalid="ignore")`` (axis-parallel rays divide by zero).
    Returns (t (...,) entry distance in metres, inf where missed; cos (...,) |cos| of the incidence).
    """
    c, s = np.cos(yaw), np.sin(yaw)
    d0, d1, dz = d[..., 0], d[..., 1], d[..., 2]
    dx = c * d0 + s * d1
    dy = c * d1 - s * d0
    # the box centre in the box-aligned frame of the sensor (the ray origin is the sensor)
    px, py, pz = c * center[0] + s * center[1], c * center[1] - s * center[0], center[2]
    ix, iy, iz = 1.0 / dx, 1.0 / dy, 1.0 / dz
    ax, bx = (px - half[0]) * ix, (px + half[0]) * ix
    ay, by = (py - half[1]) * iy, (py + half[1]) * iy
    az, bz = (pz - half[2]) * iz, (pz + half[2]) * iz
    nx, ny, nz = np.minimum(ax, bx), np.minimum(ay, by), np.minimum(az, bz)
    tnear = np.maximum(np.maximum(nx, ny), nz)
    tfar = np.minimum(np.minimum(np.maximum(ax, bx), np.maximum(ay, by)), np.maximum(az, bz))
    hit = (tnear <= tfar) & (tnear > 0)
    cos = np.where((nx >= ny) & (nx >= nz), np.abs(dx), np.where(ny >= nz, np.abs(dy), np.abs(dz)))
    return np.where(hit, tnear, np.inf), cos


def _hit_cylinder(d: np.ndarray, cxy: np.ndarray, radius: float, z0: float, z1: float,
                  planar_sq: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Rays from the origin against a vertical cylinder (side and top cap); (t, |cos incidence|).

    Args:
        d: (..., 3) unit directions; cxy: (2,) axis position; radius, z0, z1: metres.
        planar_sq: (...) precomputed dx^2 + dy^2 of ``d`` (computed when None).

    Call under ``np.errstate(divide="ignore", invalid="ignore")`` (vertical rays divide by zero).
    """
    dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
    a = dx * dx + dy * dy if planar_sq is None else planar_sq
    half_b = cxy[0] * dx + cxy[1] * dy  # -b / 2
    c0 = cxy[0] ** 2 + cxy[1] ** 2 - radius ** 2
    disc = half_b * half_b - a * c0
    t_side = (half_b - np.sqrt(np.maximum(disc, 0.0))) / a
    z = t_side * dz
    side_ok = (disc >= 0) & (t_side > 0) & (z >= z0) & (z <= z1)
    t = np.where(side_ok, t_side, np.inf)
    # cos of incidence on the side: |(p - axis) . d| / r with p = t d
    cos = np.minimum(np.abs(t_side * a - half_b) / radius, 1.0)
    if z1 < 0:  # the top cap can only be seen from above
        t_top = z1 / dz
        px, py = t_top * dx - cxy[0], t_top * dy - cxy[1]
        top = (t_top > 0) & (px * px + py * py <= radius ** 2) & (t_top < t)
        t = np.where(top, t_top, t)
        cos = np.where(top, np.abs(dz), cos)
    return t, cos


def cast(grid: RayGrid, box_center: np.ndarray, box_size: np.ndarray, box_yaw: np.ndarray,
         box_reflectivity: np.ndarray, cyl_xy: np.ndarray, cyl_radius: np.ndarray, cyl_z0: np.ndarray,
         cyl_z1: np.ndarray, cyl_reflectivity: np.ndarray, rng: np.random.Generator,
         ground_reflectivity: Callable[[np.ndarray], np.ndarray] | None = None) -> Sweep:
    """Cast one sweep; all geometry is given in the sensor's level frame.

    Args:
        grid: the sensor's rays.
        box_center: (N, 3) box centres (metres); box_size: (N, 3) l, w, h; box_yaw: (N,) radians;
            box_reflectivity: (N,) 0-1.
        cyl_xy: (M, 2) cylinder axes; cyl_radius: (M,); cyl_z0, cyl_z1: (M,) bottom / top (metres);
            cyl_reflectivity: (M,).
        rng: random generator for noise and drop-out.
        ground_reflectivity: maps ground hit positions (P, 2), level frame, to reflectivity (P,)
            (lane paint, sidewalks); a constant asphalt value when None.

    Returns:
        The ``Sweep`` (points in the level frame).
    """
    cfg = grid.config
    B, A = grid.dirs.shape[:2]
    dirs = grid.dirs
    max_r = cfg.max_range_m
    n_box, n_cyl = len(box_center), len(cyl_xy)
    unocc = np.zeros(n_box, dtype=np.int64)
    trunc = np.zeros(n_box, dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        dz = dirs[..., 2]
        depth = np.where(dz < -1e-9, -grid.height_m / dz, np.inf)  # the ground plane z = -height
        ident = np.where(depth < np.inf, GROUND_ID, NO_HIT).astype(np.int64)
        cosb = np.abs(dz)

        def update(rows: slice, cols: list[slice], hit, oid: int) -> int:
            """Depth-test one object's hits in its window; returns its unoccluded in-range hits."""
            count = 0
            for cs in cols:
                sl = (rows, cs)
                tv, cv = hit(sl)
                count += int(np.count_nonzero(tv < max_r))
                view = depth[sl]
                closer = tv < view
                if not closer.any():
                    continue
                np.copyto(view, tv, where=closer)
                np.copyto(ident[sl], oid, where=closer)
                np.copyto(cosb[sl], cv, where=closer)
            return count

        wrap = grid.full_circle
        if n_box:
            win = _windows(grid, _box_corners(box_center, box_size, box_yaw))
            trunc[:] = win.clipped
            for i in np.flatnonzero(~win.empty):
                rows, cols = win.slices(i, A, wrap)
                center, half, yaw = box_center[i], box_size[i] / 2, float(box_yaw[i])
                unocc[i] = update(rows, cols, lambda sl, c=center, h=half, y=yaw: _hit_box(dirs[sl], c, h, y), i)
        if n_cyl:
            centers = np.column_stack([cyl_xy, (cyl_z0 + cyl_z1) / 2])
            sizes = np.column_stack([2 * cyl_radius, 2 * cyl_radius, cyl_z1 - cyl_z0])
            win = _windows(grid, _box_corners(centers, sizes, np.zeros(n_cyl)))
            for j in np.flatnonzero(~win.empty):
                rows, cols = win.slices(j, A, wrap)
                update(rows, cols, lambda sl, c=cyl_xy[j], r=float(cyl_radius[j]), z0=float(cyl_z0[j]),
                       z1=float(cyl_z1[j]): _hit_cylinder(dirs[sl], c, r, z0, z1, grid.planar_sq[sl]), n_box + j)

    valid = np.flatnonzero(depth.reshape(-1) < max_r)
    keep = valid[rng.random(len(valid)) >= cfg.dropout] if cfg.dropout > 0 else valid
    t = depth.reshape(-1)[keep]
    if cfg.range_noise_m > 0:
        t = t + rng.standard_normal(len(keep), dtype=np.float32) * np.float32(cfg.range_noise_m)
    xyz = dirs.reshape(-1, 3)[keep] * t[:, None]
    ids = ident.reshape(-1)[keep]
    refl = np.concatenate([box_reflectivity, cyl_reflectivity, [GROUND_REFLECTIVITY]])[ids]  # -1 -> ground
    if ground_reflectivity is not None:
        on_ground = ids == GROUND_ID
        refl[on_ground] = ground_reflectivity(xyz[on_ground, :2])
    inten = 255.0 * refl * (0.3 + 0.7 * cosb.reshape(-1)[keep]) * (1.0 - 0.4 * t / max_r)
    inten += rng.uniform(-3.5, 3.5, len(t)).astype(np.float32)  # speckle, std 2
    points = fixed_points(np.concatenate([xyz, np.clip(inten, 0, 255)[:, None]], axis=1))  # float32 on the 1e-5 grid
    box_points = np.bincount(ids[ids >= 0], minlength=n_box + n_cyl)[:n_box].astype(np.int64)
    return Sweep(points, ids, box_points, unocc, trunc)
