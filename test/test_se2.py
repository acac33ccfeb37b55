"""core/se2.py, the numpy SE(2) helpers of the stream and of scan matching: hand-computed poses, the round
trips, and agreement with the batched torch transforms (core/transforms.py) that move the grids."""
import math

import numpy as np
import pytest
import torch

from sogmp_ros.core.se2 import compose, extrapolate, from_frame, relative, to_frame, wrap
from sogmp_ros.core.transforms import se2_apply, se2_inverse_apply


def test_compose_and_relative_by_hand():
    a = np.array([1.0, 2.0, math.pi / 2])            # at (1, 2), facing +y
    b = np.array([0.5, 0.0, math.pi / 2])            # 0.5 m ahead of a, turned left once more
    np.testing.assert_allclose(compose(a, b), [1.0, 2.5, -math.pi], atol=1e-12)   # pi wraps to -pi
    np.testing.assert_allclose(relative(a, np.array([1.0, 3.0, 0.0])), [1.0, 0.0, -math.pi / 2], atol=1e-12)
    np.testing.assert_allclose(to_frame(a, np.array([[1.0, 3.0], [0.0, 2.0]])), [[1.0, 0.0], [0.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(from_frame(a, np.array([[1.0, 0.0], [0.0, 1.0]])), [[1.0, 3.0], [0.0, 2.0]], atol=1e-12)


def test_wrap_range():
    np.testing.assert_allclose(wrap([math.pi, -math.pi, 3 * math.pi, 0.25]), [-math.pi, -math.pi, -math.pi, 0.25])
    assert -math.pi <= float(wrap(7.0)) < math.pi
    assert wrap(np.float32([4.0])).dtype == np.float32 and wrap(np.array([4.0])).dtype == np.float64


@pytest.mark.parametrize("seed", range(3))
def test_round_trips_and_torch_agree(seed):
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(-5, 5, 3), rng.uniform(-5, 5, 3)
    np.testing.assert_allclose(compose(a, relative(a, b))[:2], b[:2], atol=1e-12)
    assert abs(float(wrap(compose(a, relative(a, b))[2] - b[2]))) < 1e-12
    np.testing.assert_allclose(relative(a, compose(a, b)), [b[0], b[1], float(wrap(b[2]))], atol=1e-12)
    rel_t = se2_inverse_apply(torch.tensor(a), torch.tensor(b)).numpy()
    np.testing.assert_allclose(relative(a, b), rel_t, atol=1e-12)
    p = rng.uniform(-5, 5, (4, 2))
    back = torch.stack(se2_apply(torch.tensor(a), *torch.tensor(to_frame(a, p)).T), 1).numpy()
    np.testing.assert_allclose(back, p, atol=1e-12)
    np.testing.assert_allclose(from_frame(a, to_frame(a, p)), p, atol=1e-12)


def test_extrapolate_is_eq10():
    p = np.array([1.0, -1.0, 0.3])
    out = extrapolate(p, (2.0, 0.5), 0.1)
    np.testing.assert_allclose(out, [1.0 + 0.2 * math.cos(0.3), -1.0 + 0.2 * math.sin(0.3), 0.35], atol=1e-12)
    np.testing.assert_allclose(extrapolate(out, (2.0, 0.5), -0.1)[2], 0.3, atol=1e-12)
