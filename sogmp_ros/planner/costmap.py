"""Rolling local costmap in the odometry frame: observed, prediction and uncertainty layers (ROS-free).

The planner of the paper (section 3.3, appendix B.3) adds two costmaps to the ROS navigation stack:
one from the predicted scene (the SOGMP mean grid) and one from its uncertainty (the std grid). Every
predicted / uncertain cell becomes a *Gaussian* cost, not a lethal obstacle, "because the predicted
obstacles and uncertainty regions are not real obstacle spaces". The authors built these with
ProxemicLayer-style Gaussians; here:

Geometry
    A square window of ``size`` metres at ``resolution``, axis-aligned in the odometry frame and
    centred on the robot; its origin snaps to multiples of the resolution (costmap_2d's rolling
    window), so a static obstacle keeps its cells while the robot moves. The cost array is indexed
    ``cost[i, j]`` with i along odometry x and j along odometry y (the core convention); cell (i, j)
    covers ``[ox + i res, ox + (i+1) res) x [oy + j res, oy + (j+1) res)``.

Observed layer (costmap_2d obstacle + inflation layers)
    Valid scan returns of the latest scan (within ``obstacle_range``) mark LETHAL = 254. With d the
    Euclidean distance from a cell centre to the nearest lethal cell centre (scipy's exact EDT) and
    r_in = ``robot_radius`` (the circular footprint)::

        cost(d) = 254                                     d == 0
                  253 (INSCRIBED)                         0 < d <= r_in
                  252 exp(-k (d - r_in))                  r_in < d <= inflation_radius     (k = cost_scaling_factor)
                  0                                       otherwise

    so a trajectory whose centre passes a cell with cost >= 253 makes the robot disc touch an
    observed obstacle (dwa.py rejects those).

Prediction / uncertainty layers (Gaussian, below lethal)
    A prediction grid (docs/interfaces.md: 64 x 64 at 0.1 m, ``origin`` = pose of its corner incl. yaw) is
    resampled into the window by looking up, for every costmap cell centre, the grid cell that
    contains it (nearest neighbour through the rotated origin). Cells with p > ``prediction_threshold``
    (mean layer) or sigma > ``uncertainty_threshold`` (std layer) are "occupied" (unknown, -1 cells
    never are). Each occupied cell c adds a Gaussian ``A exp(-|x - c|^2 / (2 s2))`` (A =
    ``gaussian_amplitude``, s2 = ``gaussian_covariance`` in m^2, isotropic) and the layer keeps the
    maximum over cells, as ProxemicLayer does; values below ``gaussian_cutoff`` are dropped. The max of
    Gaussians of equal shape is a Gaussian of the distance to the nearest occupied cell::

        cost(x) = A exp(-d(x)^2 / (2 s2)),   d(x) = min_c |x - c|   (one EDT, no loop over cells)

    capped at 252 so a predicted obstacle never becomes lethal.

    ``prediction_clearance`` c > 0 (ours; 0 = off, the paper's layer): predicted or uncertain cells within
    c of an observed obstacle (a lethal cell of the observed layer) are not "occupied". The observed
    layer already costs those cells, so the Gaussian then lands only on what the prediction adds: where
    people will be, not the walls and people the robot sees now.

    ``prediction_timing`` (ours): ``horizon`` (default, the paper's layers) builds them from the grids at
    t + horizon only, and every pose of a DWA trajectory (0.1..1.5 s ahead) is costed by them.
    ``matched`` also builds one prediction + uncertainty layer per prediction step k (the grids of
    t + k dt, k = 1..n; ``Costmap.timed``), and a trajectory pose at time t + s is costed by the step
    nearest to t + s (the last step beyond the horizon): a person is avoided where they will be when
    the robot gets there, not where they will be at t + 0.6 s. The combined ``cost`` (goal field, RViz)
    stays the horizon's. It needs every step's grids: the navigation simulator has them, the ROS
    topics carry only the horizon's.

    ``prediction_reject_time`` r > 0 (ours; 0 = off; needs ``matched``): a predicted obstacle also makes
    poses inadmissible, but only at its own time. For each prediction step k with k dt <= r, the cells
    within ``robot_radius`` of a cell predicted occupied at step k (p > ``prediction_threshold``, after
    ``prediction_clearance``) form a footprint mask, and a trajectory pose whose time is within dt / 2 of
    step k's stamp costs INSCRIBED (253) there, so dwa.py rejects it. A pose later than r, or between
    steps, is never rejected by a prediction. The planner then keeps out of where a person will be
    when it would be there, and, when every trajectory meets one, stops (dwa.py's recovery turns in
    place) instead of driving into them. Uncertainty never rejects.

Layers combine by the cell-wise maximum. Modes (``MODES``): ``dwa`` observed only, ``dwa_p`` +
prediction, ``dwa_pu`` + prediction + uncertainty; nothing else differs between them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
from scipy import ndimage

from ..core.occgrid import GridMessage, from_grid_message

FREE = 0
MAX_NON_OBSTACLE = 252
INSCRIBED = 253
LETHAL = 254

#: the layers each planner mode uses (besides the observed obstacles).
MODES = {"dwa": (), "dwa_p": ("prediction",), "dwa_pu": ("prediction", "uncertainty")}
#: ``CostmapConfig.prediction_timing`` values (module docstring).
TIMINGS = ("horizon", "matched")


def check_mode(mode: str) -> str:
    if mode not in MODES:
        raise ValueError(f"planner mode must be one of {', '.join(MODES)}, got {mode!r}")
    return mode


@dataclass(frozen=True)
class CostmapConfig:
    """Local costmap parameters (defaults in config/planner.yaml)."""
    size: float = 8.0                     # m, side of the square rolling window
    resolution: float = 0.05              # m per cell
    robot_radius: float = 0.3             # m, circular footprint = inscribed radius (Turtlebot2 0.18 m + a margin
                                          # for a person's body around the legs a 2D lidar sees)
    inflation_radius: float = 0.55        # m, inflation ends here
    cost_scaling_factor: float = 10.0     # 1/m, exponential decay of the inflation (costmap_2d's default)
    obstacle_range: float = 4.0           # m, scan returns further away do not mark obstacles
    prediction_threshold: float = 0.5     # p above which a mean-grid cell is a predicted obstacle
    uncertainty_threshold: float = 0.15   # sigma above which a std-grid cell is uncertain (sigma <= 0.5)
    gaussian_amplitude: float = 200.0     # cost at an occupied predicted/uncertain cell (< 253: never lethal)
    gaussian_covariance: float = 0.25     # m^2, isotropic variance of the Gaussian (ProxemicLayer's default)
    gaussian_cutoff: float = 10.0         # Gaussian costs below this are dropped
    prediction_clearance: float = 0.0     # m: predicted/uncertain cells this close to an observed obstacle get
                                          # no Gaussian (the observed layer already costs them); 0 = off
    prediction_timing: str = "horizon"    # horizon (the paper's) | matched: each trajectory pose costed by the
                                          # prediction step of its time (module docstring)
    prediction_reject_time: float = 0.0   # s: with matched timing, poses up to this far ahead are inadmissible
                                          # inside the footprint of an obstacle predicted for their time; 0 = off

    def __post_init__(self):
        if self.prediction_timing not in TIMINGS:
            raise ValueError(f"costmap parameter prediction_timing must be one of {', '.join(TIMINGS)}, "
                             f"got {self.prediction_timing!r}")
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(f.default, str):      # choices, checked above
                continue
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"costmap parameter {f.name} must be a finite number, got {v!r}")
        if self.size <= 0 or self.resolution <= 0 or self.size < 4 * self.resolution:
            raise ValueError(f"costmap size {self.size} m / resolution {self.resolution} m: need size >= 4 cells > 0")
        if self.robot_radius < 0 or self.inflation_radius < self.robot_radius:
            raise ValueError(f"costmap needs 0 <= robot_radius ({self.robot_radius}) <= inflation_radius "
                             f"({self.inflation_radius})")
        if self.gaussian_covariance <= 0 or self.cost_scaling_factor < 0:
            raise ValueError("costmap gaussian_covariance must be > 0 and cost_scaling_factor >= 0")
        if self.prediction_clearance < 0:
            raise ValueError(f"prediction_clearance must be >= 0 m, got {self.prediction_clearance}")
        if self.prediction_reject_time < 0:
            raise ValueError(f"prediction_reject_time must be >= 0 s, got {self.prediction_reject_time}")
        if self.prediction_reject_time > 0 and self.prediction_timing != "matched":
            raise ValueError("prediction_reject_time > 0 rejects poses by the prediction step of their time: it needs "
                             f"prediction_timing: matched (got {self.prediction_timing!r})")
        if not 0 <= self.gaussian_amplitude <= MAX_NON_OBSTACLE:
            raise ValueError(f"gaussian_amplitude must be in 0..{MAX_NON_OBSTACLE} (below inscribed/lethal), "
                             f"got {self.gaussian_amplitude}")

    @property
    def cells(self) -> int:
        return int(round(self.size / self.resolution))

    @classmethod
    def from_dict(cls, d: dict) -> "CostmapConfig":
        kinds = {f.name: str if isinstance(f.default, str) else float for f in fields(cls)}
        return cls(**{k: kinds[k](v) for k, v in d.items() if k in kinds})


@dataclass
class Costmap:
    """A combined costmap and its layers (uint8 0..254, indexed [i, j] = [along x, along y])."""
    cost: np.ndarray                      # uint8 [n, n]
    origin_x: float                       # world x of the corner of cell (0, 0)
    origin_y: float
    resolution: float
    layers: dict = field(default_factory=dict)   # name -> uint8 [n, n]
    timed: np.ndarray | None = None       # uint8 [K, n, n]: prediction (+ uncertainty) cost of step k (``matched``)
    timed_stamps: np.ndarray | None = None  # [K] s: the time each timed layer predicts
    timed_block: np.ndarray | None = None  # bool [R, n, n]: footprint of the obstacles predicted at step r
                                          # (``prediction_reject_time``), for poses within half a step of
                                          # ``timed_stamps[r]``

    @property
    def shape(self) -> tuple[int, int]:
        return self.cost.shape

    def cell_centers(self):
        """World (x, y) of all cell centres, each [n, n]."""
        n0, n1 = self.cost.shape
        xs = self.origin_x + (np.arange(n0) + 0.5) * self.resolution
        ys = self.origin_y + (np.arange(n1) + 0.5) * self.resolution
        return np.meshgrid(xs, ys, indexing="ij")

    def world_to_index(self, x, y):
        """World points (any shape) -> integer (i, j) and an inside-the-window mask."""
        i = np.floor((np.asarray(x, dtype=np.float64) - self.origin_x) / self.resolution).astype(np.int64)
        j = np.floor((np.asarray(y, dtype=np.float64) - self.origin_y) / self.resolution).astype(np.int64)
        inside = (i >= 0) & (i < self.cost.shape[0]) & (j >= 0) & (j < self.cost.shape[1])
        return i, j, inside

    def lookup(self, x, y, layer: str | None = None, outside: int = FREE) -> np.ndarray:
        """Cost at world points (any shape); points outside the window get ``outside``."""
        grid = self.cost if layer is None else self.layers[layer]
        i, j, inside = self.world_to_index(x, y)
        out = np.full(i.shape, outside, dtype=np.int16)
        out[inside] = grid[i[inside], j[inside]]
        return out

    def trajectory_cost(self, x, y, t) -> np.ndarray:
        """Cost of poses x, y [K, T] reached at times t [T] (s, the clock of ``timed_stamps``): the
        combined cost, or with ``timed`` layers max(observed, the layer of the step nearest each t)."""
        if self.timed is None:
            return self.lookup(x, y)
        i, j, inside = self.world_to_index(x, y)
        step = np.abs(np.asarray(t, np.float64)[:, None] - self.timed_stamps[None, :]).argmin(axis=1)   # [T]
        step = np.broadcast_to(step, i.shape)
        out = np.zeros(i.shape, dtype=np.int16)
        out[inside] = self.timed[step[inside], i[inside], j[inside]]
        if self.timed_block is not None and len(self.timed_block):
            half = 0.5 * step_spacing(self.timed_stamps) + 1e-6
            tb = np.asarray(t, np.float64)
            near = np.abs(tb[:, None] - self.timed_stamps[None, :len(self.timed_block)])          # [T, R]
            k = near.argmin(axis=1)
            on = np.broadcast_to(near[np.arange(len(tb)), k] <= half, i.shape) & inside
            k = np.broadcast_to(k, i.shape)
            hit = np.zeros(i.shape, dtype=bool)
            hit[on] = self.timed_block[k[on], i[on], j[on]]
            out = np.where(hit, INSCRIBED, out)
        return np.maximum(self.lookup(x, y, layer="observed"), out)

    def to_grid_message(self) -> GridMessage:
        """For RViz: nav_msgs/OccupancyGrid fields, values translated as costmap_2d does
        (0 -> 0, 1..252 -> 1..98 linearly, 253 -> 99, 254 -> 100)."""
        c = self.cost.astype(np.int16)
        out = np.where(c >= 1, 1 + (c - 1) * 97 // 251, 0)
        out = np.where(c == INSCRIBED, 99, out)
        out = np.where(c >= LETHAL, 100, out).astype(np.int8)
        n0, n1 = self.cost.shape
        return GridMessage(width=n0, height=n1, resolution=self.resolution, origin_x=self.origin_x,
                           origin_y=self.origin_y, origin_yaw=0.0, data=np.ascontiguousarray(out.T).ravel())


def window_origin(x: float, y: float, cfg: CostmapConfig) -> tuple[float, float]:
    """Corner of the rolling window around (x, y), snapped to the resolution (costmap_2d updateOrigin)."""
    half = 0.5 * cfg.cells * cfg.resolution
    return (math.floor((x - half) / cfg.resolution) * cfg.resolution,
            math.floor((y - half) / cfg.resolution) * cfg.resolution)


def resample_grid(values: np.ndarray, msg: GridMessage, cmap_x: np.ndarray, cmap_y: np.ndarray) -> np.ndarray:
    """Values of a grid [i, j] (laid out as ``msg`` says, rotated origin included) at world points
    ``cmap_x``/``cmap_y`` [..] (nearest cell: the one containing the point); NaN off the grid."""
    if values.shape != (msg.width, msg.height):
        raise ValueError(f"grid values of shape {values.shape} do not match the message's "
                         f"{msg.width} x {msg.height} cells")
    col, row, inside = msg.world_to_cell(cmap_x, cmap_y)
    out = np.full(np.shape(cmap_x), np.nan)
    out[inside] = values[col[inside], row[inside]]
    return out


def inflate(lethal: np.ndarray, resolution: float, cfg: CostmapConfig, distance: np.ndarray | None = None
            ) -> np.ndarray:
    """Observed layer: lethal cells [n, n] bool -> uint8 costs with inscribed + exponential inflation.
    ``distance``: the caller's EDT of ``~lethal`` in metres, if it has one (else computed here)."""
    if not lethal.any():
        return np.zeros(lethal.shape, dtype=np.uint8)
    d = ndimage.distance_transform_edt(~lethal) * resolution if distance is None else distance   # m to the nearest lethal cell
    cost = MAX_NON_OBSTACLE * np.exp(-cfg.cost_scaling_factor * (d - cfg.robot_radius))
    cost = np.where(d <= cfg.inflation_radius, cost, 0.0)
    cost = np.where(d <= cfg.robot_radius + 1e-9, INSCRIBED, np.minimum(cost, MAX_NON_OBSTACLE))
    cost = np.where(lethal, LETHAL, cost)
    return np.rint(cost).astype(np.uint8)


def gaussian_layer(occupied: np.ndarray, resolution: float, cfg: CostmapConfig) -> np.ndarray:
    """Max over occupied cells c of A exp(-|x - c|^2 / (2 s2)) -> uint8 [n, n] (cutoff applied, <= 252)."""
    if not occupied.any():
        return np.zeros(occupied.shape, dtype=np.uint8)
    d = ndimage.distance_transform_edt(~occupied) * resolution
    cost = cfg.gaussian_amplitude * np.exp(-(d * d) / (2.0 * cfg.gaussian_covariance))
    cost = np.where(cost >= cfg.gaussian_cutoff, np.minimum(cost, MAX_NON_OBSTACLE), 0.0)
    return np.rint(cost).astype(np.uint8)


def step_spacing(stamps: np.ndarray) -> float:
    """Time between prediction steps (s): the smallest gap of ``stamps``, 0.1 s (the predictor's dt) for one step."""
    return float(np.diff(stamps).min()) if len(stamps) > 1 else 0.1


def footprint(occupied: np.ndarray, resolution: float, radius: float) -> np.ndarray:
    """Cells whose centre is within ``radius`` of an occupied cell centre (bool [n, n], one EDT)."""
    if not occupied.any():
        return np.zeros(occupied.shape, dtype=bool)
    return ndimage.distance_transform_edt(~occupied) * resolution <= radius + 1e-9


class CostmapBuilder:
    """Builds the rolling costmap for one planner mode (module docstring)."""

    def __init__(self, cfg: CostmapConfig = CostmapConfig(), mode: str = "dwa_pu"):
        self.cfg = cfg
        self.mode = check_mode(mode)

    def build(self, pose, ranges: np.ndarray | None, angles: np.ndarray | None, mean: GridMessage | None = None,
              std: GridMessage | None = None, range_min: float = 0.0, range_max: float = math.inf,
              steps: tuple | None = None, mount=None) -> Costmap:
        """Costmap around ``pose`` [x, y, theta] (odometry frame, where the scan was taken).

        ranges/angles [N]: the latest scan in the lidar's frame (invalid returns -- non-finite, outside
        [range_min, range_max] or <= 0 -- are skipped; None: no observed obstacles), the lidar at ``mount``
        (core.scan.SensorMount; None: at the robot's origin, facing forward, upright); ``mean`` /
        ``std``: prediction grids (docs/interfaces.md encoding) or None; the mode decides which are used.
        ``steps`` (``prediction_timing: matched``): (mean grids, std grids, stamps [s]) of every prediction
        step, which become ``Costmap.timed``; ignored with ``horizon`` timing.
        """
        cfg = self.cfg
        x, y, th = (float(v) for v in pose)
        n = cfg.cells
        ox, oy = window_origin(x, y, cfg)
        cm = Costmap(cost=np.zeros((n, n), dtype=np.uint8), origin_x=ox, origin_y=oy, resolution=cfg.resolution)

        lethal = np.zeros((n, n), dtype=bool)
        if ranges is not None:
            r = np.asarray(ranges, dtype=np.float64)
            a = np.asarray(angles, dtype=np.float64)
            if r.shape != a.shape:
                raise ValueError(f"scan has {r.size} ranges but {a.size} angles")
            ok = np.isfinite(r) & (r > 0) & (r >= range_min) & (r <= range_max) & (r <= cfg.obstacle_range)
            lx, ly, lth = (x, y, th) if mount is None else mount.place(x, y, th)   # the lidar's pose
            if mount is not None and mount.upside_down:
                a = -a                                           # its beams seen from above
            px = lx + r[ok] * np.cos(lth + a[ok])
            py = ly + r[ok] * np.sin(lth + a[ok])
            i, j, inside = cm.world_to_index(px, py)
            lethal[i[inside], j[inside]] = True
        d_obs = ndimage.distance_transform_edt(~lethal) * cfg.resolution if lethal.any() else None
        cm.layers["observed"] = inflate(lethal, cfg.resolution, cfg, distance=d_obs)

        want = MODES[self.mode]
        near = None
        if cfg.prediction_clearance > 0 and d_obs is not None and want:
            near = d_obs <= cfg.prediction_clearance + 1e-9
        centers = []                                    # the cell centres, computed once when a grid needs them
        done = {}                                       # (id(grid), enc, thr) -> (occupied, layer): the horizon's
                                                        # grid is also the last step

        def occupied_and_layer(msg, enc, thr):
            if msg is None:
                return np.zeros((n, n), dtype=bool), np.zeros((n, n), dtype=np.uint8)
            key = (id(msg), enc, thr)
            if key in done:
                return done[key]
            if not centers:
                centers.extend(cm.cell_centers())
            vals = resample_grid(from_grid_message(msg, enc), msg, *centers)
            occupied = np.nan_to_num(vals, nan=-1.0) > thr
            if near is not None:
                occupied &= ~near
            done[key] = out = occupied, gaussian_layer(occupied, cfg.resolution, cfg)
            return out

        def layer(msg, enc, thr):
            return occupied_and_layer(msg, enc, thr)[1]

        kinds = {"prediction": ("probability", cfg.prediction_threshold),
                 "uncertainty": ("std", cfg.uncertainty_threshold)}
        for name, msg in (("prediction", mean), ("uncertainty", std)):
            if name in want:
                cm.layers[name] = layer(msg, *kinds[name])
        if want and cfg.prediction_timing == "matched" and steps is not None:
            means, stds, stamps = steps
            if not (len(means) == len(stds) == len(stamps)) or not len(means):
                raise ValueError(f"prediction steps: {len(means)} mean grids, {len(stds)} std grids and "
                                 f"{len(stamps)} stamps; expected the same number >= 1")
            cm.timed = np.stack([np.maximum.reduce([layer(g, *kinds[name]) for name, g
                                                    in (("prediction", m_k), ("uncertainty", s_k)) if name in want])
                                 for m_k, s_k in zip(means, stds)])
            cm.timed_stamps = np.asarray(stamps, dtype=np.float64)
            if cfg.prediction_reject_time > 0:
                k_max = min(len(means), int(math.floor(cfg.prediction_reject_time / step_spacing(cm.timed_stamps)
                                                       + 1e-6)))
                cm.timed_block = np.stack([footprint(occupied_and_layer(m_k, *kinds["prediction"])[0],
                                                     cfg.resolution, cfg.robot_radius)
                                           for m_k in means[:k_max]]) if k_max else None

        cm.cost = np.maximum.reduce([cm.layers[k] for k in cm.layers])
        return cm
