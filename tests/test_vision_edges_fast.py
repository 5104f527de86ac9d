"""Vision edges: the faster helpers give exactly what the plain formulations give."""

import cv2
import numpy as np
import pytest

from graspexp.vision.edges import EdgeParams, Edges2D, _canny, _colour_gradient
from graspexp.vision.stereo_edges import _clear_outside, _unshared


@pytest.mark.parametrize(
    "rows, cols",
    [
        (slice(0, 481), slice(0, 641)),
        (slice(3, 400), slice(10, 600)),
        (slice(0, -5), slice(7, -1)),
        (slice(300, 200), slice(0, 640)),
        (slice(0, 480), slice(700, 900)),
        (slice(479, 480), slice(639, 640)),
    ],
)
def test_clear_outside_is_the_and_with_a_box(rows, cols):
    rng = np.random.default_rng(0)
    m = rng.random((480, 640)) < 0.3
    box = np.zeros_like(m)
    box[rows, cols] = True
    want = m & box
    _clear_outside(m, rows, cols)
    assert np.array_equal(m, want)


def test_unshared_is_not_in_the_kept_keys():
    rng = np.random.default_rng(1)
    for n, n_kept in ((500, 300), (500, 0), (500, 500), (1, 1), (200, 17)):
        y = np.sort(rng.integers(0, 20, n)).astype(np.int32)
        x = rng.integers(0, 40, n) / 8.0 + rng.normal(0, 0.02, n)  # many shared keys
        e = Edges2D(x, y, np.zeros((n, 2)), np.zeros((n, 2, 3)))
        kept = np.sort(rng.choice(n, n_kept, replace=False))
        key = y.astype(np.int64) * 100000 + np.round(x * 8).astype(np.int64)
        want = np.ones(n, bool) if n_kept == 0 else ~np.isin(key, key[kept])
        got = _unshared(e, kept)
        assert np.array_equal(got, want)
        if n_kept:
            assert not got[kept].any()


def _textured_image(rng):
    img = np.full((120, 160, 3), 90, np.uint8)
    img += rng.integers(0, 40, img.shape, dtype=np.uint8)  # specks: short chains
    cv2.rectangle(img, (30, 20), (110, 90), (200, 40, 30), -1)
    cv2.line(img, (5, 110), (150, 60), (20, 200, 20), 2)
    return img


def test_chain_filter_drops_exactly_the_short_components():
    rng = np.random.default_rng(2)
    img = _textured_image(rng)
    params = EdgeParams()
    edges, grad, (ys, xs) = _canny(img, params)
    raw = cv2.Canny(img, params.canny_low, params.canny_high, L2gradient=True)
    b = int(np.ceil(params.colour_offset_px)) + 2
    raw[:b], raw[-b:], raw[:, :b], raw[:, -b:] = 0, 0, 0, 0
    _n, labels, stats, _ = cv2.connectedComponentsWithStats(raw, connectivity=8)
    small = stats[:, cv2.CC_STAT_AREA] < params.min_chain
    small[0] = False
    want = raw.copy()
    want[small[labels]] = 0
    assert (raw > 0).sum() > (want > 0).sum() > 0  # some chains dropped, some kept
    assert np.array_equal(edges, want)
    assert np.array_equal(np.stack([ys, xs]), np.stack(np.nonzero(want)))
    assert grad is not None and _canny(img, params, gradient=False)[1] is None


def test_strongest_channel_ties_go_to_the_first_channel():
    rng = np.random.default_rng(3)
    grad = _colour_gradient(_textured_image(rng))
    h, w = grad.gx.shape[:2]
    # Force ties: channel 1 equal to channel 0 in places, channel 2 equal to 1 in others.
    grad.gx[::3, :, 1] = grad.gx[::3, :, 0]
    grad.gy[::3, :, 1] = grad.gy[::3, :, 0]
    grad.gx[1::3, :, 2] = -grad.gx[1::3, :, 1]
    grad.gy[1::3, :, 2] = grad.gy[1::3, :, 1]
    ys, xs = np.divmod(np.arange(h * w), w)
    gx, gy, mag = grad.at(ys, xs)
    sx = grad.gx.reshape(-1, 3).astype(np.int32)
    sy = grad.gy.reshape(-1, 3).astype(np.int32)
    k = np.argmax(sx * sx + sy * sy, axis=1)
    rows = np.arange(h * w)
    assert np.array_equal(gx, sx[rows, k].astype(np.float32))
    assert np.array_equal(gy, sy[rows, k].astype(np.float32))
    assert np.array_equal(mag, np.sqrt((sx[rows, k] ** 2 + sy[rows, k] ** 2).astype(np.float32)))
