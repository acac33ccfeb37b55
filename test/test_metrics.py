"""Metrics on cases computed by hand (WMSE, SSIM, OSPA, entropy, 95% CI)."""
import math
import warnings

import numpy as np
import pytest
import torch

from sogmp_ros.core.metrics import (class_stats, entropy, extract_targets, gap_cells, gaussian_window, off_map_cells,
                                    mean_ci95, median_frequency_weights, ospa, ospa_sets, small_object_cells, ssim,
                                    wmse)

# ---- WMSE ---------------------------------------------------------------------------------
T1 = torch.tensor([[1.0, 0.0], [0.0, 0.0]])   # 1 occupied, 3 free
P1 = torch.tensor([[0.5, 0.0], [0.5, 0.0]])   # errors^2: occ 0.25; free 0.25, 0, 0
T2 = torch.zeros(2, 2)                        # free only
P2 = torch.tensor([[0.5, 0.0], [0.0, 0.0]])


def test_wmse_per_map_weights_by_hand():
    # f_occ = 1/4, f_free = 3/4, median 1/2 -> w_occ = 2, w_free = 2/3
    ref = (2 * 0.25 + 2 / 3 * 0.25) / (2 + 3 * 2 / 3)
    assert ref == pytest.approx(0.5 * (0.25 + 0.25 / 3))       # = mean of the two class MSEs
    assert wmse(P1, T1).item() == pytest.approx(ref)
    assert wmse(P1, T1).item() != pytest.approx(((P1 - T1) ** 2).mean().item())  # not plain MSE
    # one class only: weight 1, plain MSE
    assert wmse(P2, T2).item() == pytest.approx(0.25 / 4)
    out = wmse(torch.stack([P1, P2]), torch.stack([T1, T2]))
    assert out.shape == (2,) and torch.allclose(out, torch.tensor([ref, 0.0625]))
    assert wmse(T1, T1).item() == 0.0
    with pytest.raises(ValueError, match="equal shapes"):
        wmse(P1, T1[None])


def test_wmse_dataset_weights_by_hand():
    targets = torch.stack([T1, T2])
    stats = class_stats(targets)
    # free: 7 cells over 2 maps of 4 cells; occupied: 1 cell, present in one map of 4 cells
    assert torch.equal(stats, torch.tensor([[7.0, 8.0], [1.0, 4.0]], dtype=torch.float64))
    assert torch.equal(class_stats(T1[None]) + class_stats(T2[None]), stats)   # summable over batches
    w = median_frequency_weights(targets)
    med = (7 / 8 + 1 / 4) / 2
    assert torch.allclose(w, torch.tensor([med / (7 / 8), med / (1 / 4)]))
    assert torch.allclose(median_frequency_weights(stats=stats), w)
    ref = (w[1] * 0.25 + w[0] * 0.25) / (w[1] + 3 * w[0])
    assert wmse(P1, T1, weights=w).item() == pytest.approx(ref.item())
    assert wmse(P1, T1, weights=(1.0, 1.0)).item() == pytest.approx(0.5 / 4)   # unit weights = MSE


# ---- SSIM ---------------------------------------------------------------------------------
def test_ssim_identical_maps_is_one():
    x = torch.rand(3, 64, 64, generator=torch.Generator().manual_seed(0))
    s = ssim(x, x)
    assert s.shape == (3,) and torch.allclose(s, torch.ones(3), atol=1e-5)
    assert torch.allclose(ssim(x, x, padding="same"), torch.ones(3), atol=1e-5)


@pytest.mark.parametrize("padding", ["valid", "same"])
def test_ssim_constant_maps(padding):
    a, b = 0.5, 0.25
    ref = (2 * a * b + 1e-4) / (a * a + b * b + 1e-4)   # contrast/structure term C2/C2 = 1
    s = ssim(torch.full((64, 64), a), torch.full((64, 64), b), padding=padding)
    assert s.item() == pytest.approx(ref, rel=1e-5)


def test_ssim_single_window_against_weighted_statistics():
    """An 11 x 11 map has one 'valid' window: SSIM from Gaussian-weighted moments by hand."""
    g = np.random.default_rng(0)
    x, y = g.random((11, 11)), g.random((11, 11))
    w = np.exp(-((np.arange(11) - 5.0) ** 2) / (2 * 1.5 ** 2))
    w = np.outer(w, w) / np.outer(w, w).sum()
    mx, my = (w * x).sum(), (w * y).sum()
    vx, vy = (w * (x - mx) ** 2).sum(), (w * (y - my) ** 2).sum()
    cxy = (w * (x - mx) * (y - my)).sum()
    ref = (2 * mx * my + 1e-4) * (2 * cxy + 9e-4) / ((mx ** 2 + my ** 2 + 1e-4) * (vx + vy + 9e-4))
    assert ssim(torch.tensor(x), torch.tensor(y)).item() == pytest.approx(ref, rel=1e-9)
    assert gaussian_window().sum().item() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="smaller than"):
        ssim(torch.zeros(8, 8), torch.zeros(8, 8))


def test_ssim_penalises_a_shifted_structure():
    x = torch.zeros(64, 64)
    x[20:30, 20:30] = 1
    assert ssim(x, torch.roll(x, 5, dims=0)).item() < ssim(x, torch.roll(x, 1, dims=0)).item() < 1


# ---- OSPA ---------------------------------------------------------------------------------
def _grid(cells):
    g = np.zeros((64, 64))
    for i, j in cells:
        g[i, j] = 1.0
    return g


BLOCK = [(10, 10), (10, 11), (11, 10), (11, 11)]  # mean (10.5, 10.5)


def test_extract_targets_clusters_8_connected():
    t = extract_targets(_grid(BLOCK + [(40, 40)]))
    assert np.allclose(sorted(map(tuple, t)), [(10.5, 10.5), (40.0, 40.0)])
    assert len(extract_targets(_grid([(5, 5), (6, 6)]))) == 1       # diagonal neighbours: one target
    assert len(extract_targets(_grid([(5, 5), (5, 7)]))) == 2       # a free cell between: two
    g = np.zeros((64, 64))
    g[3, 3], g[8, 8] = 0.3, 0.31                                     # threshold is strict: p > 0.3
    assert np.allclose(extract_targets(g), [(8.0, 8.0)])
    assert extract_targets(np.zeros((64, 64))).shape == (0, 2)


def test_gap_cells_by_hand():
    # occupied: a row pair 2 cells apart (one free cell between), a row pair 3 apart (two between),
    # a diagonal pair with one cell between, and a lone cell 4 cells from everything
    t = _grid([(10, 10), (10, 12), (20, 10), (20, 13), (30, 30), (32, 32), (50, 50)])
    want = {(10, 11), (20, 11), (20, 12), (31, 31)}
    got = set(map(tuple, np.argwhere(gap_cells(torch.tensor(t)).numpy())))
    assert got == want
    # filled in, each one-cell gap joins two OSPA targets into one; the two-cell gap needs both cells
    for cells in ([(10, 11)], [(31, 31)], [(20, 11), (20, 12)]):
        filled = t.copy()
        for c in cells:
            filled[c] = 1.0
        assert len(extract_targets(filled)) == len(extract_targets(t)) - 1
    # 5 apart is beyond reach 2; reach 3 sees the middle two; occupied cells are never gap cells; batched shape
    far = _grid([(5, 5), (5, 10)])
    assert not gap_cells(torch.tensor(far)).any()
    assert set(map(tuple, np.argwhere(gap_cells(torch.tensor(far), reach=3).numpy()))) == {(5, 7), (5, 8)}
    batch = gap_cells(torch.tensor(np.stack([t, far]))[None])
    assert batch.shape == (1, 2, 64, 64) and not (batch[0, 0] & torch.tensor(t > 0.5)).any()
    assert torch.equal(batch[0, 0], gap_cells(torch.tensor(t)))


def test_off_map_gap_cells_by_hand():
    # two wall pieces that m holds (a gap between them) and two legs that m lacks (a gap between them), plus a
    # leg next to the wall's end: m is off by one cell there, which the slack of one cell absorbs
    t = _grid([(10, 10), (10, 12), (40, 40), (40, 42), (10, 14)])
    m = _grid([(10, 10), (11, 12), (30, 30)])                        # (10, 12) is one cell off in m
    off = set(map(tuple, np.argwhere(off_map_cells(torch.tensor(t), torch.tensor(m)).numpy())))
    assert off == {(40, 40), (40, 42), (10, 14)}
    assert not off_map_cells(torch.tensor(t), torch.tensor(m), slack=0)[10, 10]
    assert off_map_cells(torch.tensor(t), torch.tensor(m), slack=0)[10, 12]      # no slack: a miss counts
    gaps = set(map(tuple, np.argwhere(gap_cells(torch.tensor(t)).numpy())))
    assert gaps == {(10, 11), (10, 13), (40, 41)}
    near = gap_cells(torch.tensor(t), near=off_map_cells(torch.tensor(t), torch.tensor(m)))
    # the wall gap (10, 11) is 3 cells from the off-map leg (10, 14): out of reach 2; the leg's gap and the
    # gap between the wall's end and the leg stay
    assert set(map(tuple, np.argwhere(near.numpy()))) == {(10, 13), (40, 41)}
    batch = off_map_cells(torch.tensor(np.stack([t, t]))[None], torch.tensor(np.stack([m, t]))[None])
    assert batch.shape == (1, 2, 64, 64) and batch[0, 0].sum() == 3 and not batch[0, 1].any()
    nb = gap_cells(torch.tensor(np.stack([t, t])), near=batch[0])
    assert torch.equal(nb[0], near) and not nb[1].any()


def test_small_object_cells_by_hand():
    # a lone cell, a 3-cell leg, a 4-cell blob, two single cells 3 apart (each sees the other), a 2-cell leg 4
    # cells from a wall piece (out of reach 3)
    t = _grid([(5, 5),
               (20, 20), (20, 21), (21, 21),
               (40, 40), (40, 41), (41, 40), (41, 41),
               (10, 40), (10, 43),
               (50, 10), (51, 10), (55, 10), (55, 11), (55, 12), (55, 13)])
    got = set(map(tuple, np.argwhere(small_object_cells(torch.tensor(t)).numpy())))
    assert got == {(5, 5), (20, 20), (20, 21), (21, 21), (10, 40), (10, 43), (50, 10), (51, 10)}
    # max_cells 1: only cells with nothing else within 3 cells; at reach 4 the leg's near cell (51, 10) sees the wall
    assert set(map(tuple, np.argwhere(small_object_cells(torch.tensor(t), max_cells=1).numpy()))) == {(5, 5)}
    wide = set(map(tuple, np.argwhere(small_object_cells(torch.tensor(t), reach=4).numpy())))
    assert (51, 10) not in wide and {(50, 10), (5, 5)} <= wide
    # at the border the window's padding counts as free (a 4-cell diagonal there is still one object)
    edge = _grid([(0, 0), (63, 62), (63, 63), (30, 0), (31, 1), (32, 2), (33, 3)])
    assert set(map(tuple, np.argwhere(small_object_cells(torch.tensor(edge)).numpy()))) == {(0, 0), (63, 62), (63, 63)}
    # the window is Chebyshev: 3 cells along a diagonal is within reach, (3, 4) away is not; so the L-shaped
    # 3-cell leg at (23..24, 23..24) keeps the two cells out of the lone cell's reach and loses the one in it
    diag = [(10, 10), (13, 13), (14, 14), (40, 40), (44, 44), (45, 45), (46, 46), (20, 20), (23, 23), (23, 24), (24, 23)]
    kept = set(map(tuple, np.argwhere(small_object_cells(torch.tensor(_grid(diag))).numpy())))
    assert kept == set(diag) - {(23, 23)}
    # near keeps only its own cells; batched shape; reach below max_cells is refused
    near = torch.zeros(64, 64, dtype=torch.bool)
    near[20:22, 20:22] = True
    assert set(map(tuple, np.argwhere(small_object_cells(torch.tensor(t), near=near).numpy()))) == \
        {(20, 20), (20, 21), (21, 21)}
    batch = small_object_cells(torch.tensor(np.stack([t, np.zeros_like(t)]))[None])
    assert batch.shape == (1, 2, 64, 64) and torch.equal(batch[0, 0], small_object_cells(torch.tensor(t)))
    assert not batch[0, 1].any()
    with pytest.raises(ValueError, match="reach"):
        small_object_cells(torch.tensor(t), max_cells=3, reach=2)


def test_ospa_by_hand():
    target = _grid(BLOCK + [(40, 40)])
    shifted = _grid([(i + 3, j + 4) for i, j in BLOCK] + [(40, 42)])   # distances 5 and 2
    assert ospa(shifted, target).item() == pytest.approx((5 + 2) / 2)
    extra = _grid([(i + 3, j + 4) for i, j in BLOCK] + [(40, 42), (60, 5)])  # one false target
    assert ospa(extra, target).item() == pytest.approx((5 + 2 + 10) / 3)
    far = _grid([(i + 12, j) for i, j in BLOCK] + [(40, 40)])          # 12 cells > cutoff 10
    assert ospa(far, target).item() == pytest.approx((10 + 0) / 2)
    empty = np.zeros((64, 64))
    assert ospa(empty, empty).item() == 0.0
    assert ospa(empty, target).item() == 10.0 and ospa(target, empty).item() == 10.0
    batch = ospa(torch.tensor(np.stack([shifted, empty])), torch.tensor(np.stack([target, empty])))
    assert batch.shape == (2,) and np.allclose(batch, [3.5, 0.0])


def test_ospa_sets_assignment_and_p2():
    X = [(0.0, 0.0), (10.0, 0.0)]
    Y = [(10.0, 1.0), (0.0, 1.0)]          # optimal pairing is crosswise: 1 + 1
    assert ospa_sets(X, Y) == pytest.approx(1.0)
    assert ospa_sets([(0.0, 0.0)], [(3.0, 4.0), (100.0, 100.0)], c=10, p=2) == pytest.approx(math.sqrt((25 + 100) / 2))


# ---- entropy ------------------------------------------------------------------------------
def test_entropy_by_hand():
    assert entropy(torch.full((64, 64), 0.5)).item() == pytest.approx(math.log(2))
    assert entropy(torch.full((64, 64), 0.5), normalize=True).item() == pytest.approx(1.0)
    binary = (torch.rand(2, 64, 64, generator=torch.Generator().manual_seed(0)) > 0.5).float()
    h = entropy(binary)
    assert h.shape == (2,) and torch.equal(h, torch.zeros(2))                # 0 log 0 = 0, no NaN
    p = torch.tensor([[0.25, 0.5], [0.0, 1.0]])
    ref = (-(0.25 * math.log(0.25) + 0.75 * math.log(0.75)) + math.log(2)) / 4
    assert entropy(p).item() == pytest.approx(ref)
    # sample mean of 4 binary samples with 2 of 4 occupied in every cell -> log 2
    samples = torch.tensor([1.0, 1.0, 0.0, 0.0]).view(4, 1, 1).expand(4, 8, 8)
    assert entropy(samples.mean(0)).item() == pytest.approx(math.log(2))


# ---- CI -----------------------------------------------------------------------------------
def test_mean_ci95_by_hand():
    mean, half = mean_ci95([1.0, 2.0, 3.0, 4.0, 5.0])
    # s = sqrt(2.5), sem = sqrt(0.5), t_{0.975,4} = 2.776445 (table)
    assert mean == pytest.approx(3.0) and half == pytest.approx(2.776445 * math.sqrt(0.5), rel=1e-5)
    m2, h2 = mean_ci95(np.array([[1.0, 2.0, 3.0, 4.0, 5.0], [2.0, 2.0, 2.0, 2.0, 2.0]]), axis=1)
    assert np.allclose(m2, [3.0, 2.0]) and np.allclose(h2, [half, 0.0])
    m1, h1 = mean_ci95([4.0])
    assert m1 == 4.0 and np.isnan(h1)
    with warnings.catch_warnings():                      # an empty shard: NaN, and no numpy warning
        warnings.simplefilter("error")
        m0, h0 = mean_ci95(np.zeros((0, 3)), axis=0)
    assert m0.shape == h0.shape == (3,) and np.isnan(m0).all() and np.isnan(h0).all()


def test_ospa_counts_the_objects_it_matches():
    from sogmp_ros.core.metrics import ospa
    truth = torch.zeros(2, 64, 64)
    truth[:, 10, 10] = 1.0                                   # one object
    pred = torch.zeros(2, 64, 64)
    pred[0, 10, 10] = 1.0                                    # exact
    pred[1, 10, 10] = pred[1, 40, 40] = pred[1, 50, 20] = 0.31   # the object plus two specks over 0.3
    d, n_pred, n_true = ospa(pred, truth, return_counts=True)
    assert n_true.tolist() == [1, 1] and n_pred.tolist() == [1, 3]
    assert d[0] == 0.0 and d[1] == pytest.approx(2 * 10.0 / 3)   # two unmatched specks cost c each
