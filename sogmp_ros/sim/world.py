"""Static worlds for the crowd simulator: wall segments, obstacle polygons, robot profiles, roadmap.

A :class:`Scenario` is a 2D world in metres:

- ``boundary``: one simple polygon [V, 2] enclosing the walkable area (its edges are walls);
- ``obstacles``: polygons inside it (pillars, furniture, building cores; their edges are walls);
- ``segments``: all those edges as one float64 array [S, 4] of ``(x1, y1, x2, y2)``; this is what
  the lidar and the pedestrians' obstacle force see;
- a :class:`RobotProfile` (radius, speed/acceleration limits, default lidar);
- a :class:`Roadmap` (lattice nodes with clearance + line-of-sight edges, all-pairs shortest
  paths), used for pedestrian routes and the robot's global route.

Three scenarios (``make_scenario(name)``), standing in for the paper's three datasets:

- ``lobby``: ~20 x 20 m hall with two entrance recesses, four pillars, a kiosk, two round tables,
  a reception desk, benches and a glass partition; Turtlebot2-like robot (r 0.18 m, 0.8 m/s);
  34 pedestrians (OGM-Turtlebot2, paper appendix B.1).
- ``outdoor``: 40 x 40 m plaza with a building block cut out of one corner, a fountain, trees,
  lamp posts, planters and benches; Jackal-like robot (r 0.3 m, 2.0 m/s); 40 pedestrians (OGM-Jackal).
- ``indoor``: a 16 x 12 m hall and 3 m wide corridors forming a loop around a building core;
  Spot-like robot (r 0.45 m, 1.6 m/s); 20 pedestrians (OGM-Spot).

All geometry helpers are vectorised over points x segments (numpy broadcasting).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .lidar import LidarConfig

# ----------------------------------------------------------------------------------------------
# vectorised 2D geometry
# ----------------------------------------------------------------------------------------------


def polygon_edges(poly: np.ndarray) -> np.ndarray:
    """Closed polygon [V, 2] -> its V edges as segments [V, 4] (x1, y1, x2, y2)."""
    poly = np.asarray(poly, dtype=np.float64)
    return np.concatenate([poly, np.roll(poly, -1, axis=0)], axis=1)


def signed_area(poly: np.ndarray) -> float:
    """Shoelace area of a polygon [V, 2]: > 0 when counter-clockwise."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def rectangle(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Axis-aligned rectangle polygon [4, 2] (counter-clockwise)."""
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def square(cx: float, cy: float, size: float) -> np.ndarray:
    h = size / 2.0
    return rectangle(cx - h, cy - h, cx + h, cy + h)


def regular_polygon(cx: float, cy: float, radius: float, n: int = 8) -> np.ndarray:
    """Regular n-gon [n, 2] circumscribed by a circle of ``radius`` (round tables, trees, fountains)."""
    a = np.arange(n) * (2 * np.pi / n) + np.pi / n
    return np.stack([cx + radius * np.cos(a), cy + radius * np.sin(a)], axis=1)


def point_segment_distance(points: np.ndarray, segments: np.ndarray):
    """Distances from points [N, 2] to segments [S, 4].

    Returns ``(dist [N, S], closest [N, S, 2])`` with the closest point on each segment:
    ``c = a + clip(((p - a) . e) / |e|^2, 0, 1) e``, ``e = b - a``.
    """
    p = np.asarray(points, dtype=np.float64)[:, None, :]  # [N, 1, 2]
    a = segments[None, :, 0:2]  # [1, S, 2]
    e = segments[None, :, 2:4] - a  # [1, S, 2]
    ee = np.maximum(np.sum(e * e, axis=-1), 1e-12)  # [1, S]
    u = np.clip(np.sum((p - a) * e, axis=-1) / ee, 0.0, 1.0)  # [N, S]
    closest = a + u[..., None] * e  # [N, S, 2]
    d = np.hypot(p[..., 0] - closest[..., 0], p[..., 1] - closest[..., 1])
    return d, closest


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def segments_intersect(p0: np.ndarray, p1: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Whether segments p0[M] -> p1[M] (each [M, 2]) properly cross wall segments [S, 4]: bool [M, S].

    Solves ``p0 + t (p1 - p0) = a + u (b - a)`` with ``0 <= t, u <= 1``.
    """
    d = (p1 - p0)[:, None, :]  # [M, 1, 2]
    a = segments[None, :, 0:2]
    e = segments[None, :, 2:4] - a  # [1, S, 2]
    q = a - p0[:, None, :]  # [M, S, 2]
    den = _cross(d[..., 0], d[..., 1], e[..., 0], e[..., 1])  # [M, S]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = _cross(q[..., 0], q[..., 1], e[..., 0], e[..., 1]) / den
        u = _cross(q[..., 0], q[..., 1], d[..., 0], d[..., 1]) / den
    return (np.abs(den) > 1e-12) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)


def segment_segment_distance(p0: np.ndarray, p1: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Minimum distance between segments p0[M]->p1[M] and wall segments [S, 4]: [M, S] (0 if crossing)."""
    d1, _ = point_segment_distance(p0, segments)
    d2, _ = point_segment_distance(p1, segments)
    q = np.concatenate([p0, p1], axis=1)  # [M, 4] as segments
    d3, _ = point_segment_distance(segments[:, 0:2], q)  # [S, M]
    d4, _ = point_segment_distance(segments[:, 2:4], q)
    d = np.minimum(np.minimum(d1, d2), np.minimum(d3, d4).T)
    return np.where(segments_intersect(p0, p1, segments), 0.0, d)


def points_in_polygons(points: np.ndarray, polygons: list[np.ndarray]) -> np.ndarray:
    """Even-odd rule point-in-polygon for points [N, 2] against several polygons: bool [N, P]."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if not polygons:
        return np.zeros((len(points), 0), dtype=bool)
    edges = np.concatenate([polygon_edges(p) for p in polygons])  # [E, 4]
    owner = np.concatenate([np.full(len(p), k) for k, p in enumerate(polygons)])  # [E]
    x, y = points[:, 0:1], points[:, 1:2]  # [N, 1]
    x1, y1, x2, y2 = (edges[None, :, k] for k in range(4))  # [1, E]
    straddle = (y1 > y) != (y2 > y)  # [N, E]
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
    crossing = straddle & (x < x_cross)
    onehot = np.zeros((len(edges), len(polygons)), dtype=np.int64)
    onehot[np.arange(len(edges)), owner] = 1
    return (crossing.astype(np.int64) @ onehot) % 2 == 1


# ----------------------------------------------------------------------------------------------
# robot profiles
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RobotProfile:
    """A robot model: disc of ``radius``, unicycle limits, its default lidar, and its odometry errors:
    ``odom_noise`` (std of the measured v in m/s and w in rad/s per frame) and ``odom_bias_drift``
    (std per sqrt(s) of a random walk of a relative speed-scale error and of a yaw-rate bias in
    rad/s: wheel radius and gyro biases that drift slowly). ``odom_slip`` (k_v, k_wv, k_ww): noise that
    grows with the motion, as a skid-steer base's wheel-only odometry shows (wheel slip, stamp
    latency): the measured v gets std k_v |v|, the measured w std k_wv |v| + k_ww |w| per frame.
    ``odom_yaw_scale``: std of a yaw-rate scale error drawn once per episode (an effective track width
    other than the one the odometry assumes). Zero: perfect odometry."""

    name: str
    radius: float  # m
    max_v: float  # m/s
    max_w: float  # rad/s
    max_acc_v: float  # m/s^2
    max_acc_w: float  # rad/s^2
    lidar: LidarConfig = field(default_factory=LidarConfig)
    odom_noise: tuple[float, float] = (0.0, 0.0)
    odom_bias_drift: tuple[float, float] = (0.0, 0.0)
    odom_slip: tuple[float, float, float] = (0.0, 0.0, 0.0)
    odom_yaw_scale: float = 0.0

    def to_dict(self) -> dict:
        d = {"name": self.name, "radius": self.radius, "max_v": self.max_v, "max_w": self.max_w,
             "max_acc_v": self.max_acc_v, "max_acc_w": self.max_acc_w,
             "odom_noise": list(self.odom_noise), "odom_bias_drift": list(self.odom_bias_drift)}
        if any(self.odom_slip) or self.odom_yaw_scale:   # (older datasets' meta stays as it was)
            d.update(odom_slip=list(self.odom_slip), odom_yaw_scale=self.odom_yaw_scale)
        return d


#: Turtlebot2 (Kobuki base, 0.354 m diameter) with a Hokuyo UTM-30LX, max 0.8 m/s (paper B.1).
TURTLEBOT2 = RobotProfile("turtlebot2", radius=0.18, max_v=0.8, max_w=1.5, max_acc_v=1.0, max_acc_w=2.5)
#: Clearpath Jackal (0.51 x 0.43 m), max 2.0 m/s (SCAND / OGM-Jackal).
JACKAL = RobotProfile("jackal", radius=0.30, max_v=2.0, max_w=2.0, max_acc_v=2.0, max_acc_w=3.0)
#: Boston Dynamics Spot (1.1 x 0.5 m, modelled as a disc), max 1.6 m/s (SCAND / OGM-Spot).
SPOT = RobotProfile("spot", radius=0.45, max_v=1.6, max_w=1.5, max_acc_v=1.5, max_acc_w=2.5)


# ----------------------------------------------------------------------------------------------
# roadmap
# ----------------------------------------------------------------------------------------------


@dataclass
class Roadmap:
    """Lattice nodes [M, 2] in free space, connected by line-of-sight edges; all-pairs shortest paths.

    ``dist[i, j]`` is the path length, ``pred[i, j]`` the predecessor of j on the path from i
    (scipy.sparse.csgraph.shortest_path). Only the largest connected component is kept.
    """

    nodes: np.ndarray  # [M, 2]
    dist: np.ndarray  # [M, M]
    pred: np.ndarray  # [M, M] int

    def path(self, i: int, j: int) -> np.ndarray:
        """Node indices of the shortest path i -> j (inclusive) [L]."""
        out = [j]
        while out[-1] != i:
            k = int(self.pred[i, out[-1]])
            if k < 0:
                raise ValueError(f"roadmap nodes {i} and {j} are not connected")
            out.append(k)
        return np.array(out[::-1], dtype=np.int64)

    def nearest(self, points: np.ndarray) -> np.ndarray:
        """Index of the nearest node for each point [N, 2] -> [N]."""
        d = np.linalg.norm(np.asarray(points)[:, None, :] - self.nodes[None], axis=-1)
        return np.argmin(d, axis=1)


# ----------------------------------------------------------------------------------------------
# scenario
# ----------------------------------------------------------------------------------------------


@dataclass
class Scenario:
    """A static world; see the module docstring."""

    name: str
    description: str
    boundary: np.ndarray  # [V, 2] walkable area polygon
    obstacles: list[np.ndarray]  # polygons [Vk, 2]
    robot: RobotProfile
    num_peds: int
    node_spacing: float = 1.25  # roadmap lattice spacing (m)
    node_clearance: float = 0.6  # min distance of a roadmap node to any wall (m)
    edge_clearance: float = 0.5  # min distance of a roadmap edge to any wall (m)
    max_edge: float = 6.0  # longest roadmap edge (m)
    extra_nodes: np.ndarray | None = None  # points of interest added to the lattice [K, 2]
    glass: list[np.ndarray] = field(default_factory=list)  # polygons that stop bodies but return no lidar echo
    standing: float = 0.0  # default fraction of pedestrians standing still
    dark: float = 0.0  # default fraction of dark (low-reflectivity) wall segments

    @cached_property
    def segments(self) -> np.ndarray:
        """All wall segments [S, 4] float64, oriented with free space on their left.

        (The boundary counter-clockwise, obstacles clockwise, so a one-sided ray cast is exact.)
        """
        def oriented(poly, ccw):
            return poly if (signed_area(poly) > 0) == ccw else poly[::-1]

        return np.concatenate([polygon_edges(oriented(self.boundary, True))]
                              + [polygon_edges(oriented(p, False)) for p in self.obstacles + self.glass])

    @cached_property
    def lidar_segments(self) -> np.ndarray:
        """The walls the lidar sees [S', 4]: ``segments`` without the glass (no echo from glass)."""
        if not self.glass:
            return self.segments
        return self.segments[: len(self.segments) - sum(len(p) for p in self.glass)]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the boundary."""
        lo, hi = self.boundary.min(axis=0), self.boundary.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    def inside_free(self, points: np.ndarray) -> np.ndarray:
        """Inside the boundary and outside every obstacle polygon: bool [N]."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        inb = points_in_polygons(points, [self.boundary])[:, 0]
        solid = self.obstacles + self.glass
        if not solid:
            return inb
        return inb & ~points_in_polygons(points, solid).any(axis=1)

    @cached_property
    def _seg_terms(self):
        seg = self.segments
        ex, ey = seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]
        return seg[:, 0], seg[:, 1], ex, ey, 1.0 / np.maximum(ex * ex + ey * ey, 1e-12)

    def wall_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance from points [N, 2] to the nearest wall segment [N]."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        ax, ay, ex, ey, inv = self._seg_terms
        rx, ry = pts[:, 0:1] - ax, pts[:, 1:2] - ay  # [N, S]
        u = np.clip((rx * ex + ry * ey) * inv, 0.0, 1.0)
        wx, wy = rx - u * ex, ry - u * ey
        return np.sqrt((wx * wx + wy * wy).min(axis=1))

    def is_free(self, points: np.ndarray, clearance: float) -> np.ndarray:
        """Free (inside, not in an obstacle) with at least ``clearance`` to every wall: bool [N]."""
        return self.inside_free(points) & (self.wall_distance(points) >= clearance)

    def line_of_sight(self, p0: np.ndarray, p1: np.ndarray, clearance: float = 0.0) -> np.ndarray:
        """Segments p0[M] -> p1[M] keep ``clearance`` from all walls: bool [M]."""
        p0 = np.asarray(p0, dtype=np.float64).reshape(-1, 2)
        p1 = np.asarray(p1, dtype=np.float64).reshape(-1, 2)
        if clearance <= 0:
            return ~segments_intersect(p0, p1, self.segments).any(axis=1)
        return segment_segment_distance(p0, p1, self.segments).min(axis=1) >= clearance

    def sample_free(self, rng: np.random.Generator, n: int, clearance: float,
                    avoid: np.ndarray | None = None, min_sep: float = 0.0) -> np.ndarray:
        """``n`` random free points [n, 2] with wall clearance, pairwise (and to ``avoid``) >= min_sep.

        Rejection sampling in batches (not a hot path: used at episode resets).
        """
        x0, y0, x1, y1 = self.bounds
        taken = np.zeros((0, 2)) if avoid is None else np.asarray(avoid, dtype=np.float64).reshape(-1, 2)
        out: list[np.ndarray] = []
        for _ in range(200):
            cand = rng.uniform([x0, y0], [x1, y1], size=(max(4 * n, 64), 2))
            cand = cand[self.is_free(cand, clearance)]
            for c in cand:  # greedy acceptance, a few dozen points at most
                if len(out) == n:
                    break
                if min_sep > 0 and len(taken) and np.min(np.hypot(*(taken - c).T)) < min_sep:
                    continue
                out.append(c)
                taken = np.vstack([taken, c])
            if len(out) == n:
                return np.array(out)
        raise RuntimeError(f"scenario {self.name}: could not place {n} points with clearance {clearance} m "
                           f"and separation {min_sep} m")

    @cached_property
    def roadmap(self) -> Roadmap:
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import connected_components, shortest_path

        x0, y0, x1, y1 = self.bounds
        s = self.node_spacing
        gx, gy = np.meshgrid(np.arange(x0 + s / 2, x1, s), np.arange(y0 + s / 2, y1, s), indexing="ij")
        nodes = np.stack([gx.ravel(), gy.ravel()], axis=1)
        if self.extra_nodes is not None:
            nodes = np.vstack([nodes, self.extra_nodes])
        nodes = nodes[self.is_free(nodes, self.node_clearance)]
        i, j = np.triu_indices(len(nodes), k=1)
        length = np.linalg.norm(nodes[i] - nodes[j], axis=1)
        keep = length <= self.max_edge
        i, j, length = i[keep], j[keep], length[keep]
        ok = self.line_of_sight(nodes[i], nodes[j], self.edge_clearance)
        i, j, length = i[ok], j[ok], length[ok]
        m = len(nodes)
        graph = csr_matrix((np.concatenate([length, length]), (np.concatenate([i, j]), np.concatenate([j, i]))),
                           shape=(m, m))
        _, labels = connected_components(graph, directed=False)
        main = labels == np.bincount(labels).argmax()
        idx = np.flatnonzero(main)
        graph = graph[idx][:, idx]
        dist, pred = shortest_path(graph, method="D", directed=False, return_predecessors=True)
        return Roadmap(nodes=nodes[idx], dist=dist, pred=pred)

    def to_dict(self) -> dict:
        return {"name": self.name, "description": self.description, "num_segments": int(len(self.segments)),
                "bounds": list(self.bounds), "default_peds": self.num_peds,
                **({"glass_segments": int(sum(len(p) for p in self.glass))} if self.glass else {})}


# ----------------------------------------------------------------------------------------------
# the three scenarios
# ----------------------------------------------------------------------------------------------


def _lobby() -> Scenario:
    # 20 x 20 m hall, entrance recesses (2 m wide, 1.5 m deep) in the middle of the west/east walls.
    boundary = np.array([[0, 0], [20, 0], [20, 9], [21.5, 9], [21.5, 11], [20, 11], [20, 20], [0, 20],
                         [0, 11], [-1.5, 11], [-1.5, 9], [0, 9]], dtype=np.float64)
    obstacles = [
        square(5, 5, 0.8), square(15, 5, 0.8), square(5, 15, 0.8), square(15, 15, 0.8),  # pillars
        square(10, 10, 1.6),  # information kiosk
        regular_polygon(6.5, 10, 0.5), regular_polygon(13.5, 10, 0.5),  # round tables
        rectangle(8, 16.6, 12, 17.4),  # reception desk
        rectangle(2.0, 13.0, 2.5, 15.0), rectangle(17.5, 13.0, 18.0, 15.0),  # benches
        rectangle(7.0, 2.0, 9.0, 2.5), rectangle(11.0, 2.0, 13.0, 2.5),  # benches (south)
        rectangle(15.95, 0.0, 16.05, 3.0),  # glass partition forming an alcove
        square(2.0, 2.0, 0.6), square(18.0, 18.0, 0.6), square(2.0, 18.0, 0.6),  # planters
    ]
    pois = np.array([[-0.9, 10.0], [20.9, 10.0], [10.0, 15.9], [3.2, 14.0], [16.8, 14.0], [18.0, 1.5],
                     [10.0, 18.7], [8.0, 1.2], [12.0, 1.2]])
    return Scenario("lobby", "indoor lobby hall ~20x20 m (Turtlebot2, 34 pedestrians)", boundary, obstacles,
                    TURTLEBOT2, num_peds=34, node_spacing=1.25, node_clearance=0.6, edge_clearance=0.5,
                    max_edge=6.0, extra_nodes=pois)


def _outdoor() -> Scenario:
    # 40 x 40 m plaza, a building block occupies the north-west corner.
    boundary = np.array([[0, 0], [40, 0], [40, 40], [12, 40], [12, 30], [0, 30]], dtype=np.float64)
    obstacles = [regular_polygon(20, 20, 2.5, 12)]  # fountain
    for x, y in [(10, 10), (30, 10), (30, 30), (10, 22), (20, 6), (34, 20), (20, 34)]:
        obstacles.append(square(x, y, 0.3))  # lamp posts
    for x, y in [(6, 6), (14, 14), (26, 14), (26, 26), (14, 26), (34, 34), (36, 6), (6, 20)]:
        obstacles.append(regular_polygon(x, y, 0.35, 8))  # tree trunks
    obstacles += [rectangle(24, 3, 27, 5), rectangle(3, 12, 5, 15), rectangle(31, 24, 33, 27)]  # planters
    obstacles += [rectangle(17, 12, 19.5, 12.5), rectangle(20.5, 27.5, 23, 28)]  # benches
    pois = np.array([[1.0, 1.0], [39.0, 1.0], [39.0, 39.0], [13.0, 39.0], [1.0, 29.0], [20.0, 16.5],
                     [20.0, 23.5]])
    return Scenario("outdoor", "open outdoor plaza 40x40 m, sparse structure (Jackal-like, 40 pedestrians)",
                    boundary, obstacles, JACKAL, num_peds=40, node_spacing=2.0, node_clearance=0.8,
                    edge_clearance=0.6, max_edge=9.0, extra_nodes=pois)


def _indoor() -> Scenario:
    # hall 16 x 12 m + 3 m corridors looping around a building core (L-shaped obstacle).
    boundary = np.array([[0, 0], [16, 0], [16, 4.5], [36, 4.5], [36, 25], [6.5, 25], [6.5, 12], [0, 12]],
                        dtype=np.float64)
    core = np.array([[9.5, 12], [16, 12], [16, 7.5], [33, 7.5], [33, 22], [9.5, 22]], dtype=np.float64)
    obstacles = [core, square(4, 4, 0.6), square(4, 8, 0.6), square(12, 4, 0.6),
                 rectangle(0.0, 5.5, 0.5, 6.5),  # cabinet
                 rectangle(20, 4.5, 22, 5.0), rectangle(34.0, 14, 36.0, 14.5)]  # benches in corridors
    pois = np.array([[1.0, 1.0], [1.0, 11.0], [8.0, 24.0], [35.0, 24.0], [35.0, 6.0], [15.0, 1.0]])
    return Scenario("indoor", "indoor hall 16x12 m with 3 m corridors around a core (Spot-like, 20 pedestrians)",
                    boundary, obstacles, SPOT, num_peds=20, node_spacing=1.0, node_clearance=0.6,
                    edge_clearance=0.55, max_edge=6.0, extra_nodes=pois)


def _wall(x0, y0, x1, y1, doors=(), t=0.15):
    """A straight interior wall of thickness ``t`` from (x0, y0) to (x1, y1) (axis-aligned), with
    door gaps ``doors`` = [(start, end)] along it: a list of rectangle polygons."""
    horizontal = y0 == y1
    a0, a1 = (x0, x1) if horizontal else (y0, y1)
    cuts = [a0] + [v for d in sorted(doors) for v in d] + [a1]
    out = []
    for lo, hi in zip(cuts[::2], cuts[1::2]):
        if hi - lo > 1e-9:
            out.append(rectangle(lo, y0, hi, y0 + t) if horizontal else rectangle(x0, lo, x0 + t, hi))
    return out


def _legs(x0, y0, x1, y1, size=0.05):
    """Furniture as a low-mounted 2D lidar sees it: four legs (small squares) at the corners of the
    rectangle (x0, y0)-(x1, y1), not a solid block."""
    h = size / 2
    return [square(x, y, size) for x in (x0 + h, x1 - h) for y in (y0 + h, y1 - h)]


def _chairs(centres, size=0.42):
    return [leg for cx, cy in centres for leg in _legs(cx - size / 2, cy - size / 2, cx + size / 2, cy + size / 2,
                                                        0.04)]


def _office() -> Scenario:
    # 24 x 16 m office floor: a 2.1 m corridor (y 7.15..9.25) between six rooms, 1.4 m doorways, an
    # irregular outer wall (a recess in the north wall, a jog in the east wall), a glass wall between
    # the corridor and the north-east meeting room, and the clutter of a real building: desks,
    # chairs, a meeting table, shelves, cabinets, pillars, a sofa, round tables, plants. A quarter of
    # the pedestrians stand still (chatting, queuing at the kiosk).
    boundary = np.array([[0, 0], [24, 0], [24, 6.0], [23.6, 6.0], [23.6, 10.5], [24, 10.5], [24, 16], [14, 16],
                         [14, 15.4], [10, 15.4], [10, 16], [0, 16]], dtype=np.float64)
    walls = (_wall(0, 7.0, 24, 7.0, doors=[(3.0, 4.4), (10.0, 11.4), (18.0, 19.4)])
             + _wall(0, 9.25, 14.2, 9.25, doors=[(5.0, 6.4), (12.0, 13.4)])
             + _wall(20.5, 9.25, 24, 9.25, doors=[(21.0, 22.4)])
             + _wall(8.0, 0, 8.0, 7.0, doors=[(2.0, 3.4)]) + _wall(16.0, 0, 16.0, 7.0)
             + _wall(9.0, 9.4, 9.0, 15.4) + _wall(17.0, 9.4, 17.0, 16.0, doors=[(13.0, 14.4)]))
    glass = [rectangle(14.2, 9.25, 20.5, 9.33)]                      # glass wall of the meeting room
    # a lidar 0.2-0.4 m above the floor sees tables, desks and chairs as their legs: small static
    # fragments, easily taken for a pedestrian's legs; cabinets, shelves, the sofa and the kiosk are solid
    furniture = (
        _legs(1.0, 1.0, 2.4, 1.7) + _legs(1.0, 3.8, 2.4, 4.5) + _legs(5.0, 1.0, 6.4, 1.7)       # desks (SW)
        + _chairs([(1.7, 2.2), (5.7, 2.2), (1.7, 5.0)]) + [rectangle(7.3, 4.0, 7.85, 5.4), square(4.3, 4.6, 0.4)]
        + _legs(10.5, 2.5, 13.5, 4.0) + _legs(11.7, 2.5, 12.3, 4.0, 0.08)                        # meeting table
        + _chairs([(11.0, 1.9), (13.0, 1.9), (11.0, 4.6), (13.0, 4.6), (10.0, 3.25), (14.0, 3.25)])
        + [rectangle(18.0, 1.0, 18.4, 5.0), rectangle(20.6, 1.0, 21.0, 5.0), rectangle(22.9, 1.0, 23.4, 5.0)]  # shelves
        + [rectangle(1.0, 14.6, 3.5, 15.4), regular_polygon(4.5, 12.5, 0.5), square(7.0, 13.0, 0.4)]  # sofa, table
        + _chairs([(3.6, 12.0), (5.4, 13.0)]) + [regular_polygon(0.6, 10.0, 0.25, 6)]            # plant
        + _legs(10.5, 11.0, 12.0, 11.7) + _legs(13.5, 11.0, 15.0, 11.7)                          # open-plan desks (N)
        + _legs(10.5, 13.3, 12.0, 14.0) + _legs(13.5, 13.3, 15.0, 14.0)
        + _chairs([(11.2, 12.2), (14.2, 12.2), (11.2, 14.6), (14.2, 14.6)])
        + [regular_polygon(19.5, 12.0, 0.6), regular_polygon(22.0, 14.2, 0.6), square(22.0, 11.2, 0.8)]  # NE
        + _chairs([(18.6, 12.0), (20.4, 12.0), (22.0, 13.3)])
        + [square(6.0, 8.4, 0.3), square(16.5, 8.0, 0.3)]                                       # corridor pillars / bins
    )
    pois = np.array([[3.7, 8.2], [10.7, 8.2], [18.7, 8.2], [5.7, 8.2], [12.7, 8.2], [21.7, 8.2],
                     [3.5, 5.5], [12.0, 5.6], [19.5, 6.0], [4.0, 11.0], [12.8, 12.6], [20.0, 14.5],
                     [8.5, 2.7], [17.7, 13.7]])
    return Scenario("office", "office floor 24x16 m: corridor, six rooms, doorways, furniture, glass wall, "
                    "standing people (Turtlebot2, 16 pedestrians)", boundary, walls + furniture, TURTLEBOT2,
                    num_peds=16, node_spacing=0.7, node_clearance=0.45, edge_clearance=0.4, max_edge=4.0,
                    extra_nodes=pois, glass=glass, standing=0.25, dark=0.3)


SCENARIOS = {"lobby": _lobby, "outdoor": _outdoor, "indoor": _indoor, "office": _office}


def make_scenario(name: str) -> Scenario:
    """Build a scenario by name (``lobby``, ``outdoor``, ``indoor``)."""
    try:
        return SCENARIOS[name]()
    except KeyError:
        raise ValueError(f"unknown scenario {name!r} (choose from {', '.join(SCENARIOS)})") from None
