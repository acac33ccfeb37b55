"""Prediction metrics of the paper (appendix B.1, B.2, eqs. 15-17), batched over maps.

All metrics take a predicted map ``pred`` (occupancy probabilities in [0, 1]) and a ground-truth
map ``target`` ({0, 1}), both ``[..., H, W]`` torch tensors or numpy arrays, and return one value
per map, shape ``[...]`` (torch float32 for WMSE / SSIM / entropy; numpy float64 for OSPA, which
runs DBSCAN and the Hungarian algorithm per map on the CPU).

Conventions that the paper leaves open, chosen here:

WMSE (eq. 15), weights by median frequency balancing (Eigen & Fergus 2015):
    classes: occupied (target >= 0.5) and free. freq_c = (#cells of class c) / (#cells of the maps
    in which c is present); w_c = median_c(freq_c) / freq_c. By default (``weights=None``) the
    frequencies are computed *per map*, so each map is balanced by its own content. With two
    classes present this makes WMSE = (MSE over occupied cells + MSE over free cells) / 2.
    A map with one class only (e.g. no occupied cell) has the absent class excluded, as in Eigen &
    Fergus: the median over one class is its own frequency, w = 1, and WMSE = plain MSE.
    Dataset-level weights: ``median_frequency_weights(targets)`` (or accumulate ``class_stats``
    over batches) and pass them as ``weights=(w_free, w_occ)``.

SSIM (eq. 16, Wang et al. 2004): 11 x 11 Gaussian window, sigma 1.5, C1 = (0.01 L)^2 = 1e-4,
    C2 = (0.03 L)^2 = 9e-4 with data range L = 1; population (not sample-corrected) weighted
    statistics; ``padding='valid'`` (default) averages the SSIM map only over windows fully inside
    the grid (54 x 54 of 64 x 64), which equals skimage's ``structural_similarity(...,
    gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1)``, as skimage
    crops the (win-1)/2 border before averaging. ``padding='same'`` reflect-pads instead.

OSPA (eq. 17, Schuhmacher et al. 2008) on targets extracted as in appendix B.1.2: cells with
    p > 0.3 are occupied (strict: a cell at exactly 0.3 is free); DBSCAN (scikit-learn) on the
    occupied cells' (i, j) indices in cell units with eps = 1.5, min_samples = 1, i.e. clusters are
    8-connected components (sqrt(2) <= 1.5 < 2) and an isolated cell is a target (a small
    pedestrian may be one cell; there is no noise label with min_samples = 1). The authors'
    evaluation code is not public, so this is our choice. Targets are cluster means in cell units.
    Cut-off c = 10 cells (1 m), p = 1, optimal assignment by scipy.optimize.linear_sum_assignment on
    min(c, d)^p. Both sets empty -> 0; one empty -> c.

Entropy (eq. 18, with the minus sign the paper's equation lacks):
    H = -(1/N) sum_i [p_i log p_i + (1 - p_i) log(1 - p_i)], 0 log 0 = 0, natural log (nats, max
    log 2 at p = 0.5); ``normalize=True`` divides by log 2 (bits, max 1).
"""
from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

__all__ = ["class_stats", "median_frequency_weights", "wmse", "ssim", "ssim_map", "gaussian_window",
           "extract_targets", "small_object_cells", "ospa_sets", "ospa", "entropy", "mean_ci95"]


def _as_tensor(x) -> torch.Tensor:
    """Tensor in float32 (float64 inputs stay float64)."""
    t = torch.as_tensor(x)
    return t if t.dtype == torch.float64 else t.float()


def _check_pair(pred, target):
    pred = _as_tensor(pred)
    target = _as_tensor(target).to(device=pred.device, dtype=pred.dtype)
    if pred.shape != target.shape or pred.dim() < 2:
        raise ValueError(f"pred {list(pred.shape)} and target {list(target.shape)} must be equal "
                         f"shapes [..., H, W]")
    return pred, target


# ---- WMSE ----------------------------------------------------------------------------------
def class_stats(target, threshold: float = 0.5) -> torch.Tensor:
    """Counts for median-frequency weights, summable over batches: float64 [2 classes, 2].

    Row c (0 = free, 1 = occupied): [#cells of class c, #cells of the maps containing class c].
    """
    occ = _as_tensor(target) >= threshold                             # [..., H, W]
    occ = occ.reshape(-1, occ.shape[-2] * occ.shape[-1])              # [M, N]
    n_occ = occ.sum(1).double()                                       # [M]
    n = occ.shape[1]
    counts = torch.stack([n - n_occ, n_occ], dim=1)                   # [M, 2]
    present = (counts > 0).double() * n                               # [M, 2]
    return torch.stack([counts.sum(0), present.sum(0)], dim=1)        # [2, 2]


def median_frequency_weights(target=None, *, stats=None, threshold: float = 0.5) -> torch.Tensor:
    """Dataset-level weights (w_free, w_occ) from target maps [..., H, W] or summed ``class_stats``.

    freq_c = count_c / pixels_of_maps_with_c; w_c = median(freq over present classes) / freq_c;
    a class never present gets weight 0 (it never occurs, so its weight is never used).
    """
    if stats is None:
        if target is None:
            raise ValueError("give target maps or stats")
        stats = class_stats(target, threshold)
    stats = torch.as_tensor(stats, dtype=torch.float64)
    present = stats[:, 0] > 0
    freq = torch.where(present, stats[:, 0] / stats[:, 1].clamp_min(1), torch.zeros_like(stats[:, 0]))
    med = freq[present].mean()  # the median of one or two values is their mean
    return torch.where(present, med / freq.clamp_min(1e-300), torch.zeros_like(freq)).float()


def wmse(pred, target, weights=None, threshold: float = 0.5) -> torch.Tensor:
    """Weighted MSE (eq. 15) per map: sum_i w_i (pred_i - o_i)^2 / sum_i w_i -> [...].

    weights None: per-map median-frequency weights (see module docstring); else (w_free, w_occ).
    """
    pred, target = _check_pair(pred, target)
    occ = target >= threshold
    err = (pred - target).square()
    if weights is None:
        dims = (-2, -1)
        n = occ.shape[-1] * occ.shape[-2]
        n_occ = occ.sum(dims, keepdim=True).to(pred.dtype)           # [..., 1, 1]
        n_free = n - n_occ
        f_occ, f_free = n_occ / n, n_free / n
        both = (n_occ > 0) & (n_free > 0)
        med = torch.where(both, 0.5 * (f_occ + f_free), torch.ones_like(f_occ))  # median of 2 = mean
        w_occ = torch.where(both, med / f_occ.clamp_min(1e-12), torch.ones_like(f_occ))
        w_free = torch.where(both, med / f_free.clamp_min(1e-12), torch.ones_like(f_occ))
        w = torch.where(occ, w_occ, w_free)                           # [..., H, W]
    else:
        wf, wo = torch.as_tensor(weights, dtype=pred.dtype, device=pred.device).reshape(2)
        w = torch.where(occ, wo, wf)
    return (w * err).sum((-2, -1)) / w.sum((-2, -1)).clamp_min(1e-12)


# ---- SSIM ----------------------------------------------------------------------------------
def gaussian_window(size: int = 11, sigma: float = 1.5, dtype=torch.float32, device=None):
    """Normalised 2-D Gaussian window [size, size] (sums to 1)."""
    x = torch.arange(size, dtype=torch.float64) - (size - 1) / 2
    g = torch.exp(-x.square() / (2 * sigma * sigma))
    g = g / g.sum()
    return torch.outer(g, g).to(dtype=dtype, device=device)


def ssim(pred, target, *, window: int = 11, sigma: float = 1.5, c1: float = 1e-4, c2: float = 9e-4,
         padding: str = "valid") -> torch.Tensor:
    """Mean SSIM (eq. 16) per map -> [...]; data range 1 (C1, C2 as in the paper)."""
    return ssim_map(pred, target, window=window, sigma=sigma, c1=c1, c2=c2, padding=padding).mean((-2, -1))


def ssim_map(pred, target, *, window: int = 11, sigma: float = 1.5, c1: float = 1e-4, c2: float = 9e-4,
             padding: str = "valid") -> torch.Tensor:
    """SSIM (eq. 16) of each window position [..., H', W'] (``valid``: H' = H - window + 1; ``same``: H); its mean
    over the positions is ``ssim``. Position (a, b) of ``valid`` is the window over cells a .. a + window - 1."""
    pred, target = _check_pair(pred, target)
    lead, (h, w) = pred.shape[:-2], pred.shape[-2:]
    x = pred.reshape(-1, 1, h, w)
    y = target.reshape(-1, 1, h, w).to(x.dtype)
    k = gaussian_window(window, sigma, x.dtype, x.device)[None, None]  # [1,1,win,win]
    if padding == "same":
        r = window // 2
        x, y = F.pad(x, (r, r, r, r), mode="reflect"), F.pad(y, (r, r, r, r), mode="reflect")
    elif padding != "valid":
        raise ValueError(f"padding must be 'valid' or 'same', got {padding!r}")
    if x.shape[-1] < window or x.shape[-2] < window:
        raise ValueError(f"maps {h}x{w} are smaller than the {window}x{window} SSIM window")
    stack = torch.cat([x, y, x * x, y * y, x * y], dim=1)               # [M,5,H,W]
    mom = F.conv2d(stack.reshape(-1, 1, *stack.shape[-2:]), k)         # [M*5,1,h',w']
    hw = mom.shape[-2:]
    mom = mom.reshape(stack.shape[0], 5, -1)                            # [M,5,h'*w']
    mx, my, mxx, myy, mxy = mom.unbind(1)                               # [M, windows]
    vx, vy, cxy = mxx - mx * mx, myy - my * my, mxy - mx * my
    s = ((2 * mx * my + c1) * (2 * cxy + c2)) / ((mx * mx + my * my + c1) * (vx + vy + c2))
    return s.reshape(*lead, *hw)


# ---- OSPA ----------------------------------------------------------------------------------
def extract_targets(grid, threshold: float = 0.3, eps: float = 1.5, min_samples: int = 1) -> np.ndarray:
    """One map [H, W] -> cluster means [K, 2] in (i, j) cell units (appendix B.1.2)."""
    from sklearn.cluster import DBSCAN

    g = np.asarray(grid.detach().cpu() if torch.is_tensor(grid) else grid, dtype=np.float64)
    if g.ndim != 2:
        raise ValueError(f"extract_targets takes one [H, W] map, got shape {list(g.shape)}")
    pts = np.argwhere(g > threshold).astype(np.float64)              # [P, 2]
    if len(pts) == 0:
        return np.zeros((0, 2))
    labels = DBSCAN(eps=eps, min_samples=min_samples).fit_predict(pts)
    keep = labels >= 0                                                 # drop DBSCAN noise (-1)
    if not keep.any():
        return np.zeros((0, 2))
    labels, pts = labels[keep], pts[keep]
    k = labels.max() + 1
    sums = np.zeros((k, 2))
    np.add.at(sums, labels, pts)
    return sums / np.bincount(labels, minlength=k)[:, None]


def off_map_cells(target, local_map, threshold: float = 0.5, slack: int = 1) -> torch.Tensor:
    """Occupied target cells that the local static map m does not explain: [..., H, W] -> bool [..., H, W].

    A cell is off the map when it is occupied in ``target`` and no cell of ``local_map`` within ``slack`` cells
    (Chebyshev distance; it absorbs a cell of registration error) is occupied: people, and structure that no
    input frame saw. Used by ``gap_cells(..., near=...)``, the ``--gap-near off-map`` variant of the gap term."""
    t, m = _as_tensor(target), _as_tensor(local_map)
    lead, (h, w) = t.shape[:-2], t.shape[-2:]
    k = 2 * int(slack) + 1
    static = F.max_pool2d((m >= threshold).float().reshape(-1, 1, h, w), k, stride=1, padding=int(slack))
    return ((t >= threshold).reshape(-1, 1, h, w) & (static < 0.5)).reshape(*lead, h, w)


def gap_cells(target, threshold: float = 0.5, reach: int = 2, near=None) -> torch.Tensor:
    """Free cells that lie between two occupied ones: [..., H, W] -> bool [..., H, W].

    A free cell is a gap cell when an occupied cell lies on each side of it along a row, a column or a
    diagonal, each at most ``reach`` cells away. These are the cells where a blurred prediction above OSPA's
    0.3 joins two separate targets into one cluster (DBSCAN with eps 1.5 links 8-neighbours only).
    ``near`` (bool, the target's shape), when given, keeps only the gap cells within ``reach`` cells
    (Chebyshev) of one of its cells, e.g. ``off_map_cells``: the gaps next to a person, not those between
    two pieces of static wall.
    Used by the optional gap term of training (``sogmp train --gap-weight``, ``--gap-near``) and by
    docs/experiments/ospa_fate.py."""
    t = _as_tensor(target)
    lead, (h, w) = t.shape[:-2], t.shape[-2:]
    r = int(reach)
    occ = F.pad((t >= threshold).reshape(-1, 1, h, w).float(), (r, r, r, r))[:, 0] > 0   # [M, H+2r, W+2r]

    def at(di: int, dj: int) -> torch.Tensor:                        # occupied at offset (di, dj) [M, H, W]
        return occ[:, r + di:r + di + h, r + dj:r + dj + w]

    gap = torch.zeros(occ.shape[0], h, w, dtype=torch.bool, device=t.device)
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):                # 4 line directions x reach^2 offset pairs
        ahead = torch.zeros_like(gap)
        behind = torch.zeros_like(gap)
        for a in range(1, r + 1):
            ahead |= at(di * a, dj * a)
            behind |= at(-di * a, -dj * a)
        gap |= ahead & behind
    gap &= ~at(0, 0)
    if near is not None:
        k = 2 * r + 1
        close = F.max_pool2d(_as_tensor(near).reshape(-1, 1, h, w).float(), k, stride=1, padding=r)[:, 0] > 0
        gap &= close
    return gap.reshape(*lead, h, w)


def small_object_cells(target, threshold: float = 0.5, max_cells: int = 3, reach: int = 3, near=None) -> torch.Tensor:
    """Occupied cells of small isolated objects: [..., H, W] -> bool [..., H, W].

    An occupied cell is kept when at most ``max_cells`` occupied cells (itself included) lie within ``reach``
    cells of it (Chebyshev). With ``reach >= max_cells`` every kept cell belongs to an 8-connected object of at
    most ``max_cells`` cells (a larger one has ``max_cells`` + 1 cells within that many steps of each of its
    cells), and such an object is kept whole when nothing else is occupied within ``reach`` of it: a walking
    person's leg, a thin pillar. These are the objects a blurred mean map drops below OSPA's 0.3 and OSPA charges
    the cut-off for (docs/results.md, session 8). ``near`` (bool, the target's shape), when given, keeps only
    the cells that are also in it, e.g. ``off_map_cells``. Used by the optional object term of training
    (``sogmp train --object-weight``) and by docs/experiments/ospa_fate.py."""
    t = _as_tensor(target)
    lead, (h, w) = t.shape[:-2], t.shape[-2:]
    if reach < max_cells:
        raise ValueError(f"reach ({reach}) must be >= max_cells ({max_cells}) for the kept cells to be small objects")
    occ = (t >= threshold).reshape(-1, 1, h, w).float()
    k = 2 * int(reach) + 1
    count = F.avg_pool2d(occ, k, stride=1, padding=int(reach), count_include_pad=True) * (k * k)   # [M,1,H,W]
    small = (occ[:, 0] > 0) & (count[:, 0] < max_cells + 0.5)
    if near is not None:
        small &= _as_tensor(near).reshape(-1, h, w).bool()
    return small.reshape(*lead, h, w)


def ospa_sets(X, Y, c: float = 10.0, p: float = 1.0) -> float:
    """OSPA distance (eq. 17) between point sets X [m, d] and Y [n, d]."""
    from scipy.optimize import linear_sum_assignment

    X, Y = np.asarray(X, dtype=np.float64).reshape(-1, 2), np.asarray(Y, dtype=np.float64).reshape(-1, 2)
    m, n = len(X), len(Y)
    if m == 0 and n == 0:
        return 0.0
    if m == 0 or n == 0:
        return float(c)
    d = np.minimum(np.linalg.norm(X[:, None, :] - Y[None, :, :], axis=-1), c) ** p  # [m, n]
    r, col = linear_sum_assignment(d)
    big = max(m, n)
    return float(((d[r, col].sum() + c ** p * (big - min(m, n))) / big) ** (1.0 / p))


def ospa(pred, target, *, threshold: float = 0.3, c: float = 10.0, p: float = 1.0,
         eps: float = 1.5, min_samples: int = 1, return_counts: bool = False):
    """OSPA between the targets of predicted and ground-truth maps [..., H, W] -> float64 [...].
    ``return_counts``: also the number of targets (clusters) in each predicted and true map,
    (ospa, n_pred, n_true), to tell speckle (too many) from lost objects (too few)."""
    pred, target = _check_pair(pred, target)
    lead = pred.shape[:-2]
    P = pred.reshape(-1, *pred.shape[-2:]).detach().cpu().double().numpy()
    T = target.reshape(-1, *target.shape[-2:]).detach().cpu().double().numpy()
    out = np.empty(len(P))
    n_pred, n_true = np.empty(len(P)), np.empty(len(P))
    for k in range(len(P)):  # DBSCAN + Hungarian per map: inherently per-map (evaluation only)
        X = extract_targets(P[k], threshold, eps, min_samples)
        Y = extract_targets(T[k], threshold, eps, min_samples)
        out[k] = ospa_sets(X, Y, c, p)
        n_pred[k], n_true[k] = len(X), len(Y)
    if return_counts:
        return out.reshape(tuple(lead)), n_pred.reshape(tuple(lead)), n_true.reshape(tuple(lead))
    return out.reshape(tuple(lead))


# ---- entropy -------------------------------------------------------------------------------
def entropy(prob, normalize: bool = False) -> torch.Tensor:
    """Mean per-cell Shannon entropy of a probabilistic map [..., H, W] -> [...] (nats; bits if
    ``normalize``). For S binary/probabilistic samples pass their mean over the sample axis."""
    p = _as_tensor(prob).clamp(0.0, 1.0)
    h = -(torch.xlogy(p, p) + torch.xlogy(1 - p, 1 - p)).mean((-2, -1))
    return h / math.log(2.0) if normalize else h


# ---- calibration of the published std ---------------------------------------------------------
STD_BINS = (0.0, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5001)


def std_calibration(mean, std, target, edges=STD_BINS) -> dict[str, np.ndarray]:
    """Cells binned by their predicted std (``edges``, sigma of values in [0, 1] is <= 0.5) -> per bin
    sums over all cells of the batch: ``count``, ``abs_err`` (sum |mean - o|), ``sq_err`` (sum of the
    Brier score (mean - o)^2) and ``occupied`` (sum o). Divide by ``count`` for the reliability table:
    a useful std has the error growing with it. Sums, so batches and runs simply add."""
    mean, target = _check_pair(mean, target)
    std = _as_tensor(std).to(mean.dtype)
    e = torch.as_tensor(edges, dtype=mean.dtype)
    k = (torch.bucketize(std.reshape(-1).clamp(0, float(e[-1]) - 1e-6), e, right=True) - 1).clamp(0, len(e) - 2)
    err = (mean - target).reshape(-1)
    n = len(e) - 1
    def total(w):
        return torch.zeros(n, dtype=torch.float64).index_add_(0, k, w.double()).numpy()
    return {"count": total(torch.ones_like(err)), "abs_err": total(err.abs()), "sq_err": total(err.square()),
            "occupied": total(target.reshape(-1).to(mean.dtype))}


# ---- summary statistics --------------------------------------------------------------------
def mean_ci95(values, axis: int = 0):
    """Mean and 95% confidence half-width along ``axis``: t_{0.975, n-1} * s / sqrt(n).

    Student-t quantile (scipy.stats.t) with the sample std (ddof = 1); for large n this is
    ~1.96 * SEM. n < 2 gives a NaN half-width, n = 0 a NaN mean too (an empty shard of an evaluation),
    without numpy's empty-slice warnings. NaNs in ``values`` propagate. Returns numpy arrays.
    """
    from scipy.stats import t as student_t

    v = np.asarray(values.detach().cpu() if torch.is_tensor(values) else values, dtype=np.float64)
    n = v.shape[axis]
    if n == 0:
        nan = np.full(np.delete(v.shape, axis), np.nan)
        return nan, nan.copy()
    mean = v.mean(axis=axis)
    if n < 2:
        return mean, np.full_like(mean, np.nan)
    sem = v.std(axis=axis, ddof=1) / math.sqrt(n)
    return mean, student_t.ppf(0.975, n - 1) * sem
