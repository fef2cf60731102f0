"""The static world of one simulated sequence: an urban intersection and its occluders.

Everything is built in a "site" frame: the intersection centre at the origin on the ground (z = 0),
road A along x, road B along y, right-hand traffic. ``T_world_from_site`` (a random yaw and offset per
sequence) places the site in the world; sensor frames and labels never depend on it, only the written
poses do. The world owns the lane paths (polylines with arc length) that the actors follow, the
buildings at the corners, the clutter (poles and trees, as vertical cylinders), the parked vehicles,
and the infrastructure pole.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from letvic.geometry.transforms import make_transform, rotation_z

LANE_WIDTH_M = 3.5
PARKING_STRIP_M = 2.5
SIDEWALK_M = 4.0
CROSSWALK_M = 4.0
ROAD_LENGTH_M = 130.0
#: exit lanes run this far beyond the centre, so that the ego car stays on its path for long sequences
EXIT_LENGTH_M = 260.0
#: directions of travel: 0 = +x (eastbound), 1 = +y, 2 = -x, 3 = -y; heading = direction * 90 degrees.
DIRECTIONS = (0, 1, 2, 3)


@dataclass(frozen=True)
class Path:
    """A polyline in the site ground plane that an actor follows, parametrised by arc length.

    Attributes:
        xy: (K, 2) vertices in metres, about 0.5 m apart.
        s: (K,) cumulative arc length at the vertices (metres), s[0] = 0.
        entry: (direction, lane) of the entry lane, or (-1, -1) for sidewalk routes.
        exit: (direction, lane) of the exit lane, or (-1, -1).
        stop_s: arc length of the stop line (metres; inf for routes without a signal); for sidewalk
            routes, where the crosswalk starts.
        exit_s: arc length where the exit lane starts (metres); for sidewalk routes, where the
            crosswalk ends.
        crosses: for sidewalk routes, the road (0 = A, 1 = B) the crosswalk crosses; -1 otherwise.
    """

    xy: np.ndarray
    s: np.ndarray
    entry: tuple[int, int] = (-1, -1)
    exit: tuple[int, int] = (-1, -1)
    stop_s: float = float("inf")
    exit_s: float = float("inf")
    crosses: int = -1

    @classmethod
    def from_vertices(cls, xy: np.ndarray, **kw) -> Path:
        xy = np.asarray(xy, dtype=np.float64)
        keep = np.concatenate([[True], np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-6])
        xy = xy[keep]
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
        return cls(xy, s, **kw)

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def pose(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (M, 2) and tangent headings (M,) in radians at arc lengths ``s`` (M,), clamped."""
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length)
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2)
        seg = self.xy[i + 1] - self.xy[i]
        seg_len = self.s[i + 1] - self.s[i]
        f = ((s - self.s[i]) / np.maximum(seg_len, 1e-9))[:, None]
        return self.xy[i] + f * seg, np.arctan2(seg[:, 1], seg[:, 0])


@dataclass(frozen=True)
class PathSet:
    """Several paths packed into one vertex array, for a vectorised pose lookup over many actors.

    Attributes:
        key: (V,) packed arc lengths ``path_index * stride + s`` of all vertices, ascending.
        xy: (V, 2) the vertices; start, end: (P,) first / one-past-last vertex of each path.
        length: (P,) path lengths (metres); stride: packing stride (longer than any path).
    """

    key: np.ndarray
    xy: np.ndarray
    start: np.ndarray
    end: np.ndarray
    length: np.ndarray
    stride: float

    @classmethod
    def of(cls, paths: list[Path]) -> PathSet:
        stride = 10.0 ** np.ceil(np.log10(max(p.length for p in paths) + 2.0))
        sizes = np.array([len(p.s) for p in paths])
        end = np.cumsum(sizes)
        return cls(np.concatenate([i * stride + p.s for i, p in enumerate(paths)]),
                   np.concatenate([p.xy for p in paths]), end - sizes, end, np.array([p.length for p in paths]),
                   float(stride))

    def pose(self, path_index: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (M, 2) and headings (M,) of M actors at arc lengths ``s`` on paths ``path_index``."""
        pi = np.asarray(path_index, dtype=np.int64)
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length[pi])
        i = np.searchsorted(self.key, pi * self.stride + s, side="right") - 1
        i = np.clip(i, self.start[pi], self.end[pi] - 2)
        seg = self.xy[i + 1] - self.xy[i]
        s_i = self.key[i] - pi * self.stride
        seg_len = self.key[i + 1] - self.key[i]
        f = ((s - s_i) / np.maximum(seg_len, 1e-9))[:, None]
        return self.xy[i] + f * seg, np.arctan2(seg[:, 1], seg[:, 0])


def _unit(heading: float) -> np.ndarray:
    return np.array([np.cos(heading), np.sin(heading)])


def _bezier(p0, p1, p2, p3, n: int = 40) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t ** 2 * p2 + t ** 3 * p3


def _line(a: np.ndarray, b: np.ndarray, step: float = 0.5) -> np.ndarray:
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


@dataclass(frozen=True)
class StaticBoxes:
    """Unlabelled box occluders (buildings): arrays of length N in the site frame.

    Attributes:
        center: (N, 3) metres; size: (N, 3) l, w, h metres; yaw: (N,) radians;
        reflectivity: (N,) 0-1 material reflectivity.
    """

    center: np.ndarray
    size: np.ndarray
    yaw: np.ndarray
    reflectivity: np.ndarray


@dataclass(frozen=True)
class Cylinders:
    """Vertical cylinders (poles, tree trunks, tree crowns) in the site frame.

    Attributes:
        xy: (N, 2) axis position (metres); radius: (N,) metres; z0, z1: (N,) bottom and top (metres);
        reflectivity: (N,) 0-1.
    """

    xy: np.ndarray
    radius: np.ndarray
    z0: np.ndarray
    z1: np.ndarray
    reflectivity: np.ndarray


@dataclass(frozen=True)
class ParkedObject:
    """A static labelled object (parked vehicle or traffic cone): site-frame centre, size, yaw, SPD type."""

    center: np.ndarray
    size: np.ndarray
    yaw: float
    spd_type: str


@dataclass
class Intersection:
    """The layout of one sequence.

    Attributes:
        lanes: lanes per direction for road A (along x, directions 0 / 2) and road B (1 / 3).
        half_width: road half widths (metres) of road A (extent in y) and road B (extent in x),
            including the parking strips.
        paths: all vehicle paths (straight, left, right from every entry lane).
        sidewalk_paths: pedestrian routes (along sidewalks and over crosswalks).
        buildings, clutter: unlabelled occluders.
        parked: parked vehicles and cones (labelled static objects).
        infra_position: (3,) the infrastructure LiDAR position in the site (metres).
        infra_yaw: heading of the infrastructure LiDAR (radians), towards the intersection.
        T_world_from_site: (4, 4).
    """

    lanes: tuple[int, int]
    half_width: tuple[float, float]
    paths: list[Path]
    sidewalk_paths: list[Path]
    buildings: StaticBoxes
    clutter: Cylinders
    parked: list[ParkedObject]
    infra_position: np.ndarray
    infra_yaw: float
    T_world_from_site: np.ndarray

    def road_of(self, direction: int) -> int:
        """0 for road A (directions 0, 2), 1 for road B."""
        return direction % 2

    def stop_distance(self, direction: int) -> float:
        """Distance of the stop line from the centre for traffic travelling in ``direction`` (metres)."""
        return self.half_width[1 - self.road_of(direction)] + CROSSWALK_M + 1.0

    def lane_offset(self, direction: int, lane: int) -> float:
        """Lateral offset of a lane centre to the right of the road centre line (metres)."""
        return (lane + 0.5) * LANE_WIDTH_M

    def paths_from(self, direction: int, lane: int | None = None) -> list[int]:
        """Indices of the paths entering from ``direction`` (optionally one lane)."""
        return [i for i, p in enumerate(self.paths) if p.entry[0] == direction and (lane is None or p.entry[1] == lane)]

    def ground_reflectivity(self, xy: np.ndarray) -> np.ndarray:
        """(P,) reflectivity 0-1 of the ground at site positions ``xy`` (P, 2).

        Asphalt 0.10, concrete sidewalks 0.25, lots behind them 0.18; paint 0.65: the centre line,
        dashed lane dividers (3 m dash, 6 m gap), zebra stripes (0.5 m) over both roads.
        """
        x, y = np.abs(xy[:, 0]), np.abs(xy[:, 1])
        wa, wb = self.half_width
        out = np.full(len(xy), 0.18)
        road_a, road_b = y < wa, x < wb
        out[road_a | road_b] = 0.10
        walk = (~road_a & ~road_b) & ((y < wa + SIDEWALK_M) | (x < wb + SIDEWALK_M))
        out[walk] = 0.25
        paint = np.zeros(len(xy), dtype=bool)
        for along, across, half, lanes, w_other in ((x, y, wa, self.lanes[0], wb), (y, x, wb, self.lanes[1], wa)):
            arm = (across < half) & (along > w_other + CROSSWALK_M)  # the road arm outside the junction
            paint |= arm & (across < 0.1)  # centre line (solid)
            for k in range(1, lanes):
                paint |= arm & (np.abs(across - k * LANE_WIDTH_M) < 0.08) & (np.mod(along, 9.0) < 3.0)
            zebra = (across < lanes * LANE_WIDTH_M) & (along > w_other) & (along < w_other + CROSSWALK_M)
            paint |= zebra & (np.mod(across, 1.0) < 0.5)
        out[paint] = 0.65
        return out


def _lane_point(direction: int, along: float, offset_right: float) -> np.ndarray:
    """Site xy of a point ``along`` metres in the travel direction from the centre, offset to the right."""
    h = direction * np.pi / 2
    return along * _unit(h) + offset_right * _unit(h - np.pi / 2)


def _build_paths(lanes: tuple[int, int], half_width: tuple[float, float]) -> list[Path]:
    paths: list[Path] = []
    stop = [half_width[1 - d % 2] + CROSSWALK_M + 1.0 for d in DIRECTIONS]
    for d in DIRECTIONS:
        n = lanes[d % 2]
        h = d * np.pi / 2
        for lane in range(n):
            off = (lane + 0.5) * LANE_WIDTH_M
            start = _lane_point(d, -ROAD_LENGTH_M, off)
            p_stop = _lane_point(d, -stop[d], off)
            entry = _line(start, p_stop)
            stop_s = float(np.linalg.norm(p_stop - start))
            # straight
            p_exit = _lane_point(d, stop[d], off)
            mid = _line(p_stop, p_exit)
            end = _line(p_exit, _lane_point(d, EXIT_LENGTH_M, off))
            xy = np.concatenate([entry, mid[1:], end[1:]])
            paths.append(Path.from_vertices(xy, entry=(d, lane), exit=(d, lane), stop_s=stop_s,
                                            exit_s=stop_s + float(np.linalg.norm(p_exit - p_stop))))
            turns = []
            if lane == n - 1:
                turns.append(((d - 1) % 4, lanes[((d - 1) % 4) % 2] - 1))  # right turn, outermost lane
            if lane == 0:
                turns.append(((d + 1) % 4, 0))  # left turn, innermost lane
            for d2, lane2 in turns:
                h2 = d2 * np.pi / 2
                off2 = (lane2 + 0.5) * LANE_WIDTH_M
                q = _lane_point(d2, stop[d2] * 0.6, off2)
                k = 0.55 * np.linalg.norm(q - p_stop)
                curve = _bezier(p_stop, p_stop + k * _unit(h), q - k * _unit(h2), q)
                end2 = _line(q, _lane_point(d2, EXIT_LENGTH_M, off2))
                xy = np.concatenate([entry, curve[1:], end2[1:]])
                arc = float(np.sum(np.linalg.norm(np.diff(curve, axis=0), axis=1)))
                paths.append(Path.from_vertices(xy, entry=(d, lane), exit=(d2, lane2), stop_s=stop_s,
                                                exit_s=stop_s + arc))
    return paths


def _build_sidewalks(half_width: tuple[float, float]) -> list[Path]:
    """Pedestrian routes: walk along a sidewalk towards a corner, cross, walk on (8 per corner pair)."""
    routes = []
    wa, wb = half_width
    ya = wa + SIDEWALK_M / 2  # sidewalk line along road A (|y|)
    xb = wb + SIDEWALK_M / 2  # sidewalk line along road B (|x|)
    cw_a = wb + CROSSWALK_M / 2  # crosswalk over road A sits at |x| = this
    cw_b = wa + CROSSWALK_M / 2
    far = 70.0
    for sx in (-1, 1):
        for sy in (-1, 1):
            # along road A on side sy from far (sx) towards the corner, then cross road A at x = sx * cw_a
            for road, start, corner, other, end in (
                (0, (sx * far, sy * ya), (sx * cw_a, sy * ya), (sx * cw_a, -sy * ya), (sx * far, -sy * ya)),
                (1, (sx * xb, sy * far), (sx * xb, sy * cw_b), (-sx * xb, sy * cw_b), (-sx * xb, sy * far)),
            ):
                a, b, c, d = (np.array(v, dtype=np.float64) for v in (start, corner, other, end))
                xy = np.concatenate([_line(a, b), _line(b, c)[1:], _line(c, d)[1:]])
                s_a = float(np.linalg.norm(b - a))
                routes.append(Path.from_vertices(xy, stop_s=s_a, exit_s=s_a + float(np.linalg.norm(c - b)),
                                                 crosses=road))
    return routes


def build_intersection(rng: np.random.Generator, lanes_range: tuple[int, int], infra_corner_offset_m: float,
                       parked_per_curb: tuple[int, int], clutter_per_corner: tuple[int, int],
                       infra_roadside_m: float = 0.0) -> Intersection:
    """Draw one intersection layout.

    Args:
        rng: the sequence's random generator (consumed in a fixed order: deterministic per seed).
        lanes_range: (min, max) lanes per direction.
        infra_corner_offset_m: diagonal distance of the infrastructure pole beyond the road corner,
            the pole looking at the intersection centre.
        parked_per_curb: (min, max) parked objects per curb segment.
        clutter_per_corner: (min, max) poles / trees per sidewalk segment.
        infra_roadside_m: when > 0, the pole instead stands beside one road arm this far from the
            centre, looking outwards along that arm (less overlap with the ego route).
    """
    lanes = (int(rng.integers(lanes_range[0], lanes_range[1] + 1)), int(rng.integers(lanes_range[0], lanes_range[1] + 1)))
    half_width = (lanes[0] * LANE_WIDTH_M + PARKING_STRIP_M, lanes[1] * LANE_WIDTH_M + PARKING_STRIP_M)
    wa, wb = half_width
    paths = _build_paths(lanes, half_width)
    sidewalks = _build_sidewalks(half_width)

    # infrastructure pole at one corner, looking at the centre
    qx, qy = (1 if rng.random() < 0.5 else -1), (1 if rng.random() < 0.5 else -1)
    diag = infra_corner_offset_m / np.sqrt(2.0)
    infra_xy = np.array([qx * (wb + 1.0 + diag), qy * (wa + 1.0 + diag)])
    infra_yaw = float(np.arctan2(-infra_xy[1], -infra_xy[0]))
    if infra_roadside_m > 0:
        arm = int(rng.integers(4))  # the road arm in direction ``arm`` from the centre
        side = 1.0 if rng.random() < 0.5 else -1.0
        infra_xy = infra_roadside_m * _unit(arm * np.pi / 2) + side * (half_width[arm % 2] + 1.0) * _unit(
            arm * np.pi / 2 + np.pi / 2)
        infra_yaw = float(arm * np.pi / 2 - side * np.deg2rad(8.0))  # outwards, turned slightly over the road

    # buildings: 0-2 per corner, set back behind the sidewalk
    centers, sizes, refl = [], [], []
    for sx in (-1, 1):
        for sy in (-1, 1):
            if rng.random() < 0.15:
                continue  # an open lot
            x0 = wb + SIDEWALK_M + rng.uniform(2.0, 8.0)
            y0 = wa + SIDEWALK_M + rng.uniform(2.0, 8.0)
            for _ in range(int(rng.integers(1, 3))):
                length, depth, height = rng.uniform(15, 40), rng.uniform(10, 25), rng.uniform(6, 30)
                gx, gy = rng.uniform(0, 15), rng.uniform(0, 15)
                if rng.random() < 0.5:  # along road A
                    cx, cy = sx * (x0 + gx + length / 2), sy * (y0 + depth / 2)
                    sz = (length, depth, height)
                else:
                    cx, cy = sx * (x0 + depth / 2), sy * (y0 + gy + length / 2)
                    sz = (depth, length, height)
                half = np.array(sz[:2]) / 2 + 2.0
                if np.all(np.abs(infra_xy - [cx, cy]) < half):
                    continue  # never build over the pole
                centers.append((cx, cy, height / 2))
                sizes.append(sz)
                refl.append(rng.uniform(0.25, 0.55))
    buildings = StaticBoxes(np.array(centers).reshape(-1, 3), np.array(sizes).reshape(-1, 3), np.zeros(len(centers)),
                            np.array(refl))

    # clutter on the sidewalks: poles (thin) and trees (trunk + crown), plus the infra pole itself
    cx, cr, cz0, cz1, crefl = [], [], [], [], []

    def add_cyl(x, y, r, z0, z1, rf):
        cx.append((x, y)); cr.append(r); cz0.append(z0); cz1.append(z1); crefl.append(rf)

    for road in (0, 1):
        for side in (-1, 1):
            for sign in (-1, 1):
                for _ in range(int(rng.integers(clutter_per_corner[0], clutter_per_corner[1] + 1))):
                    along = sign * rng.uniform(half_width[1 - road] + SIDEWALK_M + 2, 60.0)
                    lateral = side * (half_width[road] + SIDEWALK_M * rng.uniform(0.7, 0.9))
                    x, y = (along, lateral) if road == 0 else (lateral, along)
                    if rng.random() < 0.5:
                        add_cyl(x, y, rng.uniform(0.08, 0.2), 0.0, rng.uniform(4.0, 9.0), 0.6)
                    else:
                        add_cyl(x, y, rng.uniform(0.15, 0.3), 0.0, rng.uniform(2.5, 3.5), 0.35)
                        add_cyl(x, y, rng.uniform(1.2, 2.2), rng.uniform(2.5, 3.5), rng.uniform(5.0, 8.0), 0.45)
    # the mast, just behind the sensor (out of its forward fan) and below the lowest mount height
    behind = infra_xy - 0.4 * _unit(infra_yaw)
    add_cyl(behind[0], behind[1], 0.15, 0.0, 5.0, 0.6)
    cxy, crad = np.array(cx).reshape(-1, 2), np.array(cr)
    clear = np.linalg.norm(cxy - infra_xy, axis=1) - crad > 1.0  # nothing grows around the sensor...
    clear[-1] = True  # ...except its own mast
    clutter = Cylinders(cxy[clear], crad[clear], np.array(cz0)[clear], np.array(cz1)[clear], np.array(crefl)[clear])

    # parked vehicles in the parking strips, away from the intersection; a few traffic cones
    parked: list[ParkedObject] = []
    for d in DIRECTIONS:
        road = d % 2
        stop = half_width[1 - road] + CROSSWALK_M + 1.0
        off = lanes[road] * LANE_WIDTH_M + PARKING_STRIP_M / 2
        n = int(rng.integers(parked_per_curb[0], parked_per_curb[1] + 1))
        along = -stop - 8.0 - rng.uniform(0, 6)
        for _ in range(n):
            length = rng.uniform(4.2, 4.9)
            xy = _lane_point(d, along - length / 2, off)
            parked.append(ParkedObject(np.array([xy[0], xy[1], 0.75]), np.array([length, rng.uniform(1.75, 1.9), 1.5]),
                                       float(d * np.pi / 2), "Car"))
            along -= length + rng.uniform(1.0, 8.0)
        if rng.random() < 0.3:
            xy = _lane_point(d, -stop - rng.uniform(20, 40), lanes[road] * LANE_WIDTH_M + 0.3)
            parked.append(ParkedObject(np.array([xy[0], xy[1], 0.35]), np.array([0.4, 0.4, 0.7]), 0.0, "TrafficCone"))

    site_yaw = rng.uniform(-np.pi, np.pi)
    T_world_from_site = make_transform(rotation_z(site_yaw), [rng.uniform(-500, 500), rng.uniform(-500, 500), rng.uniform(-2, 2)])
    return Intersection(lanes, half_width, paths, sidewalks, buildings, clutter, parked,
                        np.array([infra_xy[0], infra_xy[1], 0.0]), infra_yaw, T_world_from_site)
