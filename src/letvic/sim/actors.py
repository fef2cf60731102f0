"""Road users and their motion: sizes per SPD type, lane following with a signal cycle, pedestrians.

Vehicles and two/three-wheelers follow lane paths of the ``Intersection`` with the Intelligent
Driver Model (accelerate, brake, queue behind the leader and at a red stop line); they enter at the
start of their path with Poisson arrivals and leave at its end. Pedestrians walk sidewalk routes at
constant speed. The whole sequence is integrated once (``simulate_traffic``), giving a ``Traffic``
whose ``snapshot(t)`` interpolates every actor's box at any time, so that the two sensors can sample
the same motion at their own (phase-shifted) clocks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from letvic.sim.world import Intersection, Path, PathSet

#: SPD type -> (mean l, w, h), (std l, w, h) in metres.
SIZE_PRIORS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "Car": ((4.5, 1.85, 1.5), (0.3, 0.08, 0.08)),
    "Van": ((5.1, 1.95, 2.1), (0.3, 0.08, 0.15)),
    "Truck": ((9.0, 2.5, 3.3), (1.5, 0.1, 0.3)),
    "Bus": ((11.8, 2.55, 3.2), (0.4, 0.05, 0.1)),
    "Pedestrian": ((0.6, 0.6, 1.7), (0.08, 0.08, 0.08)),
    "Cyclist": ((1.8, 0.6, 1.7), (0.1, 0.05, 0.06)),
    "Motorcyclist": ((2.0, 0.8, 1.6), (0.1, 0.06, 0.06)),
    "Tricyclist": ((2.7, 1.2, 1.7), (0.2, 0.08, 0.1)),
    "TrafficCone": ((0.4, 0.4, 0.7), (0.02, 0.02, 0.05)),
}
VEHICLE_MIX = (("Car", 0.62), ("Van", 0.14), ("Truck", 0.10), ("Bus", 0.14))
WHEELER_MIX = (("Cyclist", 0.45), ("Motorcyclist", 0.35), ("Tricyclist", 0.20))
#: desired speed (min, max) in m/s per SPD type
DESIRED_SPEED = {"Car": (9.0, 14.0), "Van": (8.0, 13.0), "Truck": (7.0, 11.0), "Bus": (7.0, 10.0),
                 "Cyclist": (3.0, 5.5), "Motorcyclist": (6.0, 10.0), "Tricyclist": (3.0, 5.0)}

# IDM parameters
_A_MAX, _B_COMF, _S0, _T_HEAD = 1.5, 2.5, 2.0, 1.3
_YELLOW_S = 4.0
#: pedestrians walk at least this fast on a crosswalk (m/s)
_CROSSING_SPEED = 1.5


def draw_size(rng: np.random.Generator, spd_type: str) -> np.ndarray:
    """(3,) l, w, h in metres drawn from the type's prior (clipped to +-2.5 std)."""
    mean, std = SIZE_PRIORS[spd_type]
    return np.asarray(mean) + np.clip(rng.standard_normal(3), -2.5, 2.5) * np.asarray(std)


@dataclass(frozen=True)
class SignalCycle:
    """Two-phase signal: road A (directions 0, 2) green, yellow + all-red, road B green, yellow + all-red.

    Attributes:
        green_s: (green of road A, green of road B) in seconds.
        offset_s: where in the cycle t = 0 falls (seconds).
    """

    green_s: tuple[float, float]
    offset_s: float

    @property
    def period_s(self) -> float:
        return self.green_s[0] + self.green_s[1] + 2 * _YELLOW_S

    def is_green(self, t: float, direction: int) -> bool:
        """True while traffic travelling in ``direction`` may cross the stop line at time ``t``."""
        c = (t + self.offset_s) % self.period_s
        if direction % 2 == 0:
            return c < self.green_s[0]
        start = self.green_s[0] + _YELLOW_S
        return start <= c < start + self.green_s[1]

    def green_remaining(self, t: float, road: int) -> float:
        """Seconds of green left for road ``road`` (0 = A, 1 = B) at time ``t``; 0 when not green."""
        c = (t + self.offset_s) % self.period_s
        start = 0.0 if road == 0 else self.green_s[0] + _YELLOW_S
        end = start + self.green_s[road]
        return end - c if start <= c < end else 0.0


@dataclass
class Snapshot:
    """All labelled actors present at one time, in the site frame (arrays of length N).

    Attributes:
        uid: (N,) int actor ids, stable over the sequence.
        spd_type: (N,) object array of SPD types.
        center: (N, 3) box centres (metres); size: (N, 3) l, w, h; yaw: (N,) radians;
        velocity: (N, 2) m/s; reflectivity: (N,) 0-1; is_ego: (N,) bool.
    """

    uid: np.ndarray
    spd_type: np.ndarray
    center: np.ndarray
    size: np.ndarray
    yaw: np.ndarray
    velocity: np.ndarray
    reflectivity: np.ndarray
    is_ego: np.ndarray

    def __len__(self) -> int:
        return len(self.uid)


@dataclass
class Traffic:
    """The integrated motion of one sequence.

    Attributes:
        paths: the paths actors refer to (lane paths followed by sidewalk routes).
        times: (K,) simulation times in seconds (recording starts at 0).
        s: (K, M) arc length of each of the M moving actors at each time; NaN while absent.
        path_index: (M,) path of each moving actor.
        spd_type, size, reflectivity: per moving actor; static objects are appended in snapshots.
        ego_uid: uid of the ego vehicle (one of the moving actors).
        static_*: parked vehicles and cones.
        signal: the signal cycle.
        lateral: (M,) sideways offset of each moving actor from its path (metres, + to the left).
    """

    paths: list[Path]
    times: np.ndarray
    s: np.ndarray
    path_index: np.ndarray
    spd_type: np.ndarray
    size: np.ndarray
    reflectivity: np.ndarray
    ego_uid: int
    static_center: np.ndarray
    static_size: np.ndarray
    static_yaw: np.ndarray
    static_type: np.ndarray
    signal: SignalCycle
    lateral: np.ndarray

    @property
    def num_moving(self) -> int:
        return self.s.shape[1]

    def _s_at(self, t: float) -> np.ndarray:
        dt = self.times[1] - self.times[0]
        k = int(np.clip(np.floor((t - self.times[0]) / dt), 0, len(self.times) - 2))
        f = (t - self.times[k]) / dt
        return (1 - f) * self.s[k] + f * self.s[k + 1]

    @property
    def path_set(self) -> PathSet:
        """All paths packed for vectorised lookups (built once)."""
        ps = self.__dict__.get("_path_set")
        if ps is None:
            ps = PathSet.of(self.paths)
            self.__dict__["_path_set"] = ps
        return ps

    def _kinematics(self, t: float, which: np.ndarray | None = None):
        """(present uids, xy (N, 2), yaw (N,), velocity (N, 2)) of the moving actors at time ``t``."""
        h = 0.05
        s0, s1, s2 = self._s_at(t - h), self._s_at(t), self._s_at(t + h)
        present = np.flatnonzero(np.isfinite(s1)) if which is None else which[np.isfinite(s1[which])]
        xy, yaw = self.path_set.pose(self.path_index[present], s1[present])
        xy = xy + self.lateral[present, None] * np.stack([-np.sin(yaw), np.cos(yaw)], axis=1)
        # speed along the path from a central (one-sided at the ends of presence) difference
        a0, a2 = np.isfinite(s0[present]), np.isfinite(s2[present])
        lo = np.where(a0, s0[present], s1[present])
        hi = np.where(a2, s2[present], s1[present])
        speed = (hi - lo) / np.maximum(h * a0 + h * a2, 1e-9)
        vel = speed[:, None] * np.stack([np.cos(yaw), np.sin(yaw)], axis=1)
        return present, xy, yaw, vel

    def ego_pose(self, t: float) -> tuple[np.ndarray, float, np.ndarray]:
        """Ego (x, y) site position (metres), heading (radians) and velocity (2,) m/s at time ``t``."""
        present, xy, yaw, vel = self._kinematics(t, np.array([self.ego_uid]))
        if len(present) == 0:
            raise ValueError(f"the ego car is not in the scene at t = {t:.3f} s")
        return xy[0], float(yaw[0]), vel[0]

    def snapshot(self, t: float, include_static: bool = True) -> Snapshot:
        """Every actor present at time ``t`` (seconds), with velocities from a central difference."""
        present, xy, yaws, vel = self._kinematics(t)
        centers = np.concatenate([xy, np.zeros((len(present), 1))], axis=1)
        centers[:, 2] = self.size[present, 2] / 2
        snap = Snapshot(present.astype(np.int64), self.spd_type[present], centers, self.size[present], yaws, vel,
                        self.reflectivity[present], present == self.ego_uid)
        if include_static and len(self.static_type):
            n = len(self.static_type)
            m = self.num_moving
            snap = Snapshot(
                np.concatenate([snap.uid, np.arange(m, m + n)]),
                np.concatenate([snap.spd_type, self.static_type]),
                np.concatenate([snap.center, self.static_center]),
                np.concatenate([snap.size, self.static_size]),
                np.concatenate([snap.yaw, self.static_yaw]),
                np.concatenate([snap.velocity, np.zeros((n, 2))]),
                np.concatenate([snap.reflectivity, np.full(n, 0.5)]),
                np.concatenate([snap.is_ego, np.zeros(n, dtype=bool)]),
            )
        return snap


@dataclass(frozen=True)
class EgoPlan:
    """The ego car's route: which path, where it starts at t = 0, and its desired speed."""

    path_index: int
    start_s: float
    desired_speed: float


def simulate_traffic(rng: np.random.Generator, world: Intersection, ego: EgoPlan, seconds: float, warmup_s: float,
                     dt: float, rate_per_lane_hz: float, cyclist_share: float, pedestrians: tuple[int, int],
                     green_s: tuple[float, float]) -> Traffic:
    """Integrate the traffic of one sequence from ``-warmup_s`` to ``seconds + 0.5`` s.

    The ego car is inserted at t = 0 at ``ego.start_s`` on its path (actors in its way are removed) and
    then obeys the same car-following and signal rules as everyone else.
    """
    signal = SignalCycle((float(rng.uniform(*green_s)), float(rng.uniform(*green_s))), float(rng.uniform(0, 60)))
    paths = list(world.paths)
    lane_paths: dict[tuple[int, int], list[int]] = {}
    for i, p in enumerate(paths):
        lane_paths.setdefault(p.entry, []).append(i)
    entries = sorted(lane_paths)
    attrs = _PathAttrs.of(paths)
    n_steps = int(np.ceil((seconds + 0.5 + warmup_s) / dt)) + 1
    times = -warmup_s + dt * np.arange(n_steps)

    # per-actor growing lists
    path_of: list[int] = []
    types: list[str] = []
    sizes: list[np.ndarray] = []
    v0: list[float] = []
    refl: list[float] = []
    cap = 64
    s_hist = np.full((n_steps, cap), np.nan)
    s_now = np.full(cap, np.nan)
    v_now = np.zeros(cap)
    ego_uid = -1
    committed = np.zeros(0, dtype=bool)
    was_green = [signal.is_green(times[0], d) for d in range(4)]

    def spawn(pi: int, spd_type: str, s: float, v: float, desired: float) -> int:
        nonlocal s_hist, s_now, v_now
        uid = len(path_of)
        if uid >= s_hist.shape[1]:
            s_hist = np.concatenate([s_hist, np.full_like(s_hist, np.nan)], axis=1)
            s_now = np.concatenate([s_now, np.full(len(s_now), np.nan)])
            v_now = np.concatenate([v_now, np.zeros(len(v_now))])
        path_of.append(pi)
        types.append(spd_type)
        sizes.append(draw_size(rng, spd_type))
        v0.append(desired)
        refl.append(float(rng.uniform(0.2, 0.7)))
        s_now[uid] = s
        v_now[uid] = v
        return uid

    def draw_type(entry: tuple[int, int]) -> str:
        outer = entry[1] == world.lanes[entry[0] % 2] - 1
        mix = WHEELER_MIX if (outer and rng.random() < cyclist_share) else VEHICLE_MIX
        names, probs = zip(*mix)
        return str(rng.choice(names, p=np.asarray(probs) / np.sum(probs)))

    for k, t in enumerate(times):
        # arrivals
        for e in entries:
            if rng.random() < rate_per_lane_hz * dt:
                n = len(path_of)
                same = [u for u in range(n) if np.isfinite(s_now[u]) and paths[path_of[u]].entry == e]
                if all(s_now[u] - sizes[u][0] > 10.0 for u in same):
                    spd = draw_type(e)
                    pi = int(rng.choice(lane_paths[e], p=_movement_probs(paths, lane_paths[e])))
                    des = float(rng.uniform(*DESIRED_SPEED[spd]))
                    spawn(pi, spd, 0.0, min(des, 8.0), des)
        # the ego car enters at t = 0
        if ego_uid < 0 and t >= -1e-9:
            e = paths[ego.path_index].entry
            n = len(path_of)
            for u in range(n):
                if np.isfinite(s_now[u]) and paths[path_of[u]].entry == e and ego.start_s - 14 < s_now[u] < ego.start_s + 12:
                    s_now[u] = np.nan
            ego_uid = spawn(ego.path_index, "Car", ego.start_s, ego.desired_speed, ego.desired_speed)
            sizes[ego_uid] = np.array([4.6, 1.86, 1.5])
        n = len(path_of)
        s = s_now[:n]
        v = v_now[:n]
        alive = np.isfinite(s)
        s_hist[k, :n] = s
        if k == n_steps - 1:
            break
        pidx = np.asarray(path_of, dtype=np.int64)
        length = np.array([z[0] for z in sizes]) if n else np.zeros(0)
        gap_m, leader = _leader_gaps(attrs, pidx, s, length, alive)
        lead_v = np.where(leader >= 0, v[np.maximum(leader, 0)], v)
        # red stop lines act as standing leaders for actors that have not reached them; when the light
        # turns, an actor too close to stop (more than 4 m/s^2 needed) is committed and goes through
        if len(committed) < n:
            committed = np.concatenate([committed, np.zeros(n - len(committed), dtype=bool)])
        for d in range(4):
            green = signal.is_green(t, d)
            mine = attrs.entry_dir[pidx] == d
            if green:
                committed[:n][mine] = False
                was_green[d] = True
                continue
            dist = np.where(mine, attrs.stop_s[pidx], np.inf) - (s + length / 2)
            if was_green[d]:
                committed[:n] |= mine & alive & (dist <= v ** 2 / (2 * 4.0)) & (dist > -0.5)
                was_green[d] = False
            g = np.where((dist > -0.5) & ~committed[:n], dist, np.inf)
            upd = g < gap_m
            gap_m = np.where(upd, g, gap_m)
            lead_v = np.where(upd, 0.0, lead_v)
        # permissive left turns yield: wait at the stop line while oncoming traffic is about to enter
        # (within 4 s or 5 m of its stop line) or is still inside the intersection
        left = attrs.left_turn[pidx] & alive
        if left.any():
            front = s + length / 2
            oncoming = alive & ~attrs.left_turn[pidx] & (front > attrs.stop_s[pidx] - np.maximum(5.0, 4.0 * v)) \
                & (s - length / 2 < attrs.exit_s[pidx])
            busy = np.zeros(4, dtype=bool)
            busy[np.unique(attrs.entry_dir[pidx][oncoming])] = True
            dist = attrs.stop_s[pidx] - front
            wait = left & busy[(attrs.entry_dir[pidx] + 2) % 4] & (dist > -0.5)
            g = np.where(wait, dist, np.inf)
            upd = g < gap_m
            gap_m = np.where(upd, g, gap_m)
            lead_v = np.where(upd, 0.0, lead_v)
        des = np.asarray(v0)
        s_star = _S0 + v * _T_HEAD + v * (v - lead_v) / (2 * np.sqrt(_A_MAX * _B_COMF))
        acc = _A_MAX * (1 - (v / des) ** 4 - (np.maximum(s_star, 0) / np.maximum(gap_m, 0.1)) ** 2)
        acc = np.clip(acc, -8.0, _A_MAX)
        v_new = np.maximum(v + acc * dt, 0.0)
        s_new = s + 0.5 * (v + v_new) * dt
        done = alive & (s_new > attrs.length[pidx] - 1.0)
        if 0 <= ego_uid < n and done[ego_uid]:  # the ego car never leaves: it stops at the end of its path
            done[ego_uid] = False
            s_new[ego_uid], v_new[ego_uid] = attrs.length[pidx[ego_uid]] - 1.0, 0.0
        s_new[done] = np.nan
        s_now[:n] = np.where(alive, s_new, np.nan)
        v_now[:n] = np.where(alive, v_new, 0.0)

    n = len(path_of)
    s_hist = s_hist[:, :n]
    path_index = np.asarray(path_of, dtype=np.int64)
    spd_types = np.asarray(types, dtype=object)
    size_arr = np.asarray(sizes).reshape(-1, 3)
    refl_arr = np.asarray(refl)

    # pedestrians: walk sidewalk routes at their own speed (some stand), keep a lateral place on the
    # sidewalk, and start over a crosswalk only while the crossed road is red for long enough
    n_start = int(rng.integers(pedestrians[0], pedestrians[1] + 1))
    # arrivals keep the crowd roughly constant: a walker stays about a minute on a route
    n_new = int(rng.poisson(n_start * (times[-1] - times[0]) / 60.0))
    n_ped = n_start + n_new
    start_k = np.concatenate([np.zeros(n_start, dtype=np.int64), rng.integers(0, n_steps, n_new)])
    base = len(paths)
    paths.extend(world.sidewalk_paths)
    routes = rng.integers(len(world.sidewalk_paths), size=n_ped)
    ped_path = (base + routes).astype(np.int64)
    speed = np.where(rng.random(n_ped) < 0.15, 0.0, rng.uniform(0.9, 1.6, n_ped))
    route_len = np.array([world.sidewalk_paths[r].length for r in routes])
    cw_start = np.array([world.sidewalk_paths[r].stop_s for r in routes])
    cw_len = np.array([world.sidewalk_paths[r].exit_s for r in routes]) - cw_start
    crosses = np.array([world.sidewalk_paths[r].crosses for r in routes])
    ped_lateral = -rng.uniform(0.2, 1.3, n_ped)  # keep right: walkers in opposite directions pass
    wait_at = cw_start - rng.uniform(0.2, 2.0, n_ped)  # where each one waits before the kerb
    s_ped = np.where(np.arange(n_ped) < n_start, rng.uniform(0.05, 0.95, n_ped) * route_len, 0.0)
    mid_road = (s_ped > wait_at) & (s_ped < cw_start + cw_len)  # nobody starts on the carriageway
    s_ped = np.where(mid_road, cw_start + cw_len + rng.uniform(0.5, 15.0, n_ped), s_ped)
    cross_speed = np.maximum(speed, _CROSSING_SPEED)
    ped_s = np.full((n_steps, n_ped), np.nan)
    for k, t in enumerate(times):
        ped_s[k] = np.where((s_ped >= 0) & (s_ped <= route_len) & (k >= start_k), s_ped, np.nan)
        on_crosswalk = (s_ped > wait_at) & (s_ped < cw_start + cw_len)
        nxt = s_ped + np.where(k >= start_k, np.where(on_crosswalk, cross_speed, speed), 0.0) * dt
        entering = (s_ped <= wait_at) & (nxt > wait_at)
        if entering.any():
            # the crossed road stays red while the other road is green, plus the yellow after it
            red_left = np.array([signal.green_remaining(t, 1 - r) for r in (0, 1)])[crosses] + _YELLOW_S
            ok = red_left * cross_speed >= cw_len + (cw_start - wait_at)
            nxt = np.where(entering & ~ok, s_ped, nxt)
        # do not walk into the person ahead on the same route and in the same lane of the sidewalk
        ahead = s_ped[None, :] - s_ped[:, None]
        present = (k >= start_k) & (s_ped <= route_len)
        close = (routes[:, None] == routes[None, :]) & (np.abs(ped_lateral[:, None] - ped_lateral[None, :]) < 0.65)
        close &= present[:, None] & present[None, :]
        ahead = np.where(close & (ahead > 0), ahead, np.inf)
        limit = s_ped + ahead.min(axis=1, initial=np.inf) - 0.7
        # (on a crosswalk people spread out rather than queue, so nobody is held up there)
        s_ped = np.where((nxt > limit) & ~on_crosswalk, np.maximum(s_ped, np.minimum(nxt, limit)), nxt)
    ped_size = np.stack([draw_size(rng, "Pedestrian") for _ in range(n_ped)]) if n_ped else np.zeros((0, 3))

    # keep only the recorded span (plus a margin for the velocity difference)
    keep = times >= -0.2
    static = world.parked
    return Traffic(
        paths=paths,
        times=times[keep],
        s=np.concatenate([s_hist, ped_s], axis=1)[keep],
        path_index=np.concatenate([path_index, ped_path]),
        spd_type=np.concatenate([spd_types, np.full(n_ped, "Pedestrian", dtype=object)]),
        size=np.concatenate([size_arr, ped_size]),
        reflectivity=np.concatenate([refl_arr, rng.uniform(0.2, 0.5, n_ped)]),
        ego_uid=ego_uid,
        static_center=np.array([p.center for p in static]).reshape(-1, 3),
        static_size=np.array([p.size for p in static]).reshape(-1, 3),
        static_yaw=np.array([p.yaw for p in static]),
        static_type=np.array([p.spd_type for p in static], dtype=object),
        signal=signal,
        lateral=np.concatenate([np.zeros(n), ped_lateral]),
    )


def _movement_probs(paths: list[Path], options: list[int]) -> np.ndarray:
    """Straight paths are three times as likely as each turn."""
    w = np.array([3.0 if paths[i].entry[0] == paths[i].exit[0] else 1.0 for i in options])
    return w / w.sum()


@dataclass(frozen=True)
class _PathAttrs:
    """Per-path arrays used by the vectorised car-following step."""

    entry_key: np.ndarray
    entry_dir: np.ndarray
    exit_key: np.ndarray
    stop_s: np.ndarray
    exit_s: np.ndarray
    length: np.ndarray
    left_turn: np.ndarray

    @classmethod
    def of(cls, paths: list[Path]) -> _PathAttrs:
        return cls(
            np.array([p.entry[0] * 10 + p.entry[1] for p in paths]), np.array([p.entry[0] for p in paths]),
            np.array([p.exit[0] * 10 + p.exit[1] for p in paths]), np.array([p.stop_s for p in paths]),
            np.array([p.exit_s for p in paths]), np.array([p.length for p in paths]),
            np.array([p.exit[0] == (p.entry[0] + 1) % 4 for p in paths]),
        )


def _leader_gaps(attrs: _PathAttrs, pidx: np.ndarray, s: np.ndarray, length: np.ndarray,
                 alive: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bumper gap (metres) to the nearest leader of each actor and the leader's index.

    Actors interact when they share the entry lane (before the follower's stop line), the path, or the
    exit lane (both past the start of the exit lane). Returns (gap (n,) with inf when there is no
    leader, leader index (n,) int with -1 when there is none).
    """
    n = len(pidx)
    if n == 0:
        return np.zeros(0), np.zeros(0, dtype=np.int64)
    entry, exit_ = attrs.entry_key[pidx], attrs.exit_key[pidx]
    stop, exit_s = attrs.stop_s[pidx], attrs.exit_s[pidx]
    ss = np.where(alive, s, -1e9)
    ds = ss[None, :] - ss[:, None]  # (i, j): s_j - s_i
    same_entry = (entry[:, None] == entry[None, :]) & (ss[:, None] < stop[:, None] + 2.0)
    same_path = pidx[:, None] == pidx[None, :]
    e = ss - exit_s
    de = e[None, :] - e[:, None]
    same_exit = (exit_[:, None] == exit_[None, :]) & (e[:, None] > 0) & (e[None, :] > 0)
    rel = np.where((same_entry | same_path) & (ds > 0), ds, np.inf)
    rel = np.minimum(rel, np.where(same_exit & (de > 0) & ~same_path, de, np.inf))
    valid = alive[:, None] & alive[None, :]
    np.fill_diagonal(valid, False)
    rel = np.where(valid, rel, np.inf)
    j = np.argmin(rel, axis=1)
    d = rel[np.arange(n), j]
    gap = d - (length + length[j]) / 2
    has = np.isfinite(d)
    return np.where(has, np.maximum(gap, 0.05), np.inf), np.where(has, j, -1)
