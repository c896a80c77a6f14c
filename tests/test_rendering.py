"""Tests for rrr3_gym.rendering: frame shape, content at known places, caching, errors."""

from __future__ import annotations

import matplotlib
import matplotlib.image as mpimg
import numpy as np
import pytest

from rrr3_gym import RRR3Params
from rrr3_gym import rendering as R
from rrr3_gym import trajectories as TR
from rrr3_gym.errors import InvalidInputError

P = RRR3Params()
PATH = TR.PAPER.pose(np.linspace(0.0, 5.0, 501))[:, :2]


def _legs(p, pose):
    """B, C (3, 2) from the geometry of Eqs. A.4-A.8 (independent of rrr3_gym.kinematics)."""
    x, y, phi = pose
    a = phi + p.platform_angles
    C = np.array([x, y]) - p.l3 * np.stack([np.cos(a), np.sin(a)], -1)
    d = C - p.base
    r = np.linalg.norm(d, axis=-1)
    psi = np.arccos((p.l1**2 - p.l2**2 + r**2) / (2 * p.l1 * r))
    theta = np.arctan2(d[:, 1], d[:, 0]) + p.branch * psi
    B = p.base + p.l1 * np.stack([np.cos(theta), np.sin(theta)], -1)
    return B, C


def _pixel(renderer, xy):
    """Row, column of world point xy [m] in a frame of ``renderer``."""
    x0, x1, y0, y1 = renderer.view
    width, height = renderer.size
    col = (xy[0] - x0) / (x1 - x0) * width
    row = (y1 - xy[1]) / (y1 - y0) * height
    return int(row), int(col)


def _close_to(rgb, hex_colour, tol=40):
    want = np.array([int(hex_colour[k : k + 2], 16) for k in (1, 3, 5)])
    return np.abs(rgb.astype(int) - want).max() <= tol


@pytest.fixture
def renderer():
    with R.Renderer(P) as r:
        yield r


def test_frame_shape_dtype_and_sizes(renderer):
    pose = np.array([0.5, 0.3, -np.pi / 2])
    B, C = _legs(P, pose)
    frame = renderer.frame(B, C, pose, PATH, PATH[:100], PATH[100], info_text="t = 1.00 s")
    assert frame.shape == (480, 480, 3)
    assert frame.dtype == np.uint8
    wide = R.render_frame(P, B, C, pose, PATH, None, size=(333, 201))
    assert wide.shape == (201, 333, 3)


def test_drawn_elements_are_where_the_geometry_says(renderer):
    pose = np.array([0.6, 0.3, -np.pi / 2 + 0.1])
    B, C = _legs(P, pose)
    trace = PATH[:150]
    frame = renderer.frame(B, C, pose, PATH, trace, desired_xy=PATH[150])
    for i in range(3):
        # proximal link i: blue at its midpoint; distal link: orange at its midpoint
        assert _close_to(frame[_pixel(renderer, (P.base[i] + B[i]) / 2)], R._PROXIMAL), i
        assert _close_to(frame[_pixel(renderer, (B[i] + C[i]) / 2)], R._DISTAL), i
        # motor O_i: dark square
        assert frame[_pixel(renderer, P.base[i])].max() < 90, i
    # platform interior (halfway between P and C1): light green fill
    inside = frame[_pixel(renderer, (pose[:2] + C[0]) / 2)].astype(int)
    assert inside[1] > inside[0] + 15 and inside[1] > inside[2] + 15, inside
    # desired point: red cross
    assert _close_to(frame[_pixel(renderer, PATH[150])], R._TRACE, tol=60)
    # outside the robot: white background
    assert frame[_pixel(renderer, (1.35, 1.3))].min() > 200


def test_trace_and_path_are_drawn(renderer):
    pose = np.array([0.6, 0.3, -np.pi / 2])
    B, C = _legs(P, pose)
    without = renderer.frame(B, C, pose, None, None)
    with_path = renderer.frame(B, C, pose, PATH, None)
    with_trace = renderer.frame(B, C, pose, PATH, PATH + [0.0, 0.0])
    redness = lambda f: np.sum((f[..., 0] > 180) & (f[..., 1] < 90) & (f[..., 2] < 90))  # noqa: E731
    assert np.count_nonzero(np.any(without != with_path, axis=-1)) > 200
    assert redness(with_trace) > redness(with_path) + 200


def test_frame_changes_with_pose_and_is_deterministic(renderer):
    pose_a = np.array([0.55, 0.25, -np.pi / 2])
    pose_b = np.array([0.65, 0.35, -np.pi / 2 + 0.15])
    frame_a = renderer.frame(*_legs(P, pose_a), pose_a, PATH, None)
    frame_b = renderer.frame(*_legs(P, pose_b), pose_b, PATH, None)
    changed = np.count_nonzero(np.any(frame_a != frame_b, axis=-1))
    assert changed > 2000, changed
    # the cached figure gives the same picture as a fresh one
    np.testing.assert_array_equal(renderer.frame(*_legs(P, pose_a), pose_a, PATH, None), frame_a)
    np.testing.assert_array_equal(R.render_frame(P, *_legs(P, pose_a), pose_a, PATH, None), frame_a)


def test_png_round_trip(renderer, tmp_path):
    pose = np.array([0.6, 0.3, -np.pi / 2])
    frame = renderer.frame(*_legs(P, pose), pose, PATH, PATH[:250], PATH[250], info_text="err 1 mm")
    path = tmp_path / "frame.png"
    mpimg.imsave(path, frame)
    back = (mpimg.imread(path)[..., :3] * 255).round().astype(np.uint8)
    np.testing.assert_array_equal(back, frame)


def test_default_view_covers_every_elbow_position():
    view = R.default_view(P)
    np.testing.assert_allclose(view, (-0.45, 1.45, -0.45, 0.5 * np.sqrt(3) + 0.45))
    angles = np.linspace(-np.pi, np.pi, 73)
    elbows = P.base[:, None, :] + P.l1 * np.stack([np.cos(angles), np.sin(angles)], -1)
    assert elbows[..., 0].min() >= view[0] and elbows[..., 0].max() <= view[1]
    assert elbows[..., 1].min() >= view[2] and elbows[..., 1].max() <= view[3]
    # widened, never cropped, to the frame aspect
    with R.Renderer(P, size=(640, 320)) as r:
        x0, x1, y0, y1 = r.view
        assert (x1 - x0) / (y1 - y0) == pytest.approx(2.0)
        assert x0 <= view[0] and x1 >= view[1] and y0 == pytest.approx(view[2])


def test_bad_inputs(renderer):
    pose = np.array([0.6, 0.3, -np.pi / 2])
    B, C = _legs(P, pose)
    with pytest.raises(
        InvalidInputError, match=r"B must have shape \(3, 2\) \[m\], got shape \(2, 3\)"
    ):
        renderer.frame(B.T, C, pose, PATH, None)
    with pytest.raises(InvalidInputError, match="C must be finite"):
        renderer.frame(B, np.full((3, 2), np.nan), pose, PATH, None)
    with pytest.raises(InvalidInputError, match=r"trace_xy must have shape \(n, 2\)"):
        renderer.frame(B, C, pose, PATH, np.zeros(5))
    with pytest.raises(InvalidInputError, match="info_text must be a str or None"):
        renderer.frame(B, C, pose, PATH, None, info_text=3)
    with pytest.raises(InvalidInputError, match=r"size must be two integers in 16..4096"):
        R.Renderer(P, size=(480.5, 480))
    with pytest.raises(InvalidInputError, match=r"view must be finite with x_min < x_max"):
        R.Renderer(P, view=(1.0, 0.0, 0.0, 1.0))
    with pytest.raises(InvalidInputError, match="p must be an RRR3Params"):
        R.Renderer("paper")


def test_close_is_idempotent():
    r = R.Renderer(P)
    r.close()
    r.close()
    with pytest.raises(RuntimeError, match="Renderer is closed"):
        r.frame(np.zeros((3, 2)), np.zeros((3, 2)), np.zeros(3), None, None)


def test_human_window_without_display_raises_clear_error(monkeypatch):
    # The check reads the backend matplotlib would use; Agg is what a headless machine gets.
    monkeypatch.setattr(matplotlib, "get_backend", lambda: "agg")
    with pytest.raises(
        R.DisplayUnavailableError, match=r"render_mode='human' needs an interactive"
    ):
        R.HumanWindow()
    assert issubclass(R.DisplayUnavailableError, RuntimeError)
