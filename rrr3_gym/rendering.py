"""Pictures of the manipulator: ``render_mode="rgb_array"`` frames and a ``"human"`` window.

A frame shows, in a fixed world view (by default every position an elbow can take,
:func:`default_view`; equal scale on both axes):

- the base triangle O1 O2 O3 and the three motors O_i (dark squares),
- each leg: proximal link O_i -> B_i (thick blue), distal link B_i -> C_i (orange),
- the platform triangle C1 C2 C3 (green), its centre P and an orientation tick from P
  along (cos phi, sin phi),
- the desired path (grey dashed), the trace of P so far (red), the current desired point
  (red cross), and an optional text box (top left).

:class:`Renderer` keeps one matplotlib figure (Agg canvas, no pyplot, no display needed) and
only updates its artists per frame; :func:`render_frame` is the one-shot form.
:class:`HumanWindow` shows frames in an interactive matplotlib window and raises
:class:`DisplayUnavailableError` when only a non-interactive backend is available.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from rrr3_gym._validate import is_int, is_real
from rrr3_gym.errors import InvalidInputError, RRR3Error
from rrr3_gym.params import RRR3Params

__all__ = [
    "Renderer",
    "render_frame",
    "HumanWindow",
    "DisplayUnavailableError",
    "default_view",
    "display_available",
]

_VIEW_MARGIN = 0.05  # [m] around the envelope of the elbows


def default_view(p: RRR3Params) -> tuple[float, float, float, float]:
    """Fixed world view box (x_min, x_max, y_min, y_max) [m]: the motors' bounding box grown
    by l1 + 0.05 m, so every elbow B_i (within l1 of its motor) is always in the picture.
    For the paper's robot (-0.45, 1.45, -0.45, 1.32)."""
    lo, hi = p.base.min(axis=0) - p.l1 - _VIEW_MARGIN, p.base.max(axis=0) + p.l1 + _VIEW_MARGIN
    return (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))


_DPI = 100.0
_PROXIMAL = "#1f77b4"
_DISTAL = "#ff7f0e"
_PLATFORM = "#2ca02c"
_TRACE = "#d62728"


class DisplayUnavailableError(RRR3Error, RuntimeError):
    """No interactive matplotlib backend (e.g. no display): ``render_mode="human"`` cannot
    open a window. Use ``render_mode="rgb_array"`` instead."""


def _points(name: str, value, shape_tail: tuple[int, ...], allow_empty: bool = False):
    """``value`` as a float64 array of shape (3, 2) / (3,) / (n, 2); None -> empty (n = 0)."""
    if value is None and allow_empty:
        return np.zeros((0, 2))
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a float array, got {value!r}") from exc
    if allow_empty:
        if arr.size == 0:
            return np.zeros((0, 2))
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise InvalidInputError(f"{name} must have shape (n, 2) [m], got shape {arr.shape}")
    elif arr.shape != shape_tail:
        raise InvalidInputError(f"{name} must have shape {shape_tail} [m], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be finite, got non-finite values")
    return arr


def _view(view) -> tuple[float, float, float, float]:
    try:
        x0, x1, y0, y1 = (float(v) for v in view)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"view must be (x_min, x_max, y_min, y_max) [m], got {view!r}"
        ) from exc
    if not (np.isfinite([x0, x1, y0, y1]).all() and x0 < x1 and y0 < y1):
        raise InvalidInputError(
            f"view must be finite with x_min < x_max and y_min < y_max, got {view!r}"
        )
    return (x0, x1, y0, y1)


def _size(size) -> tuple[int, int]:
    try:
        width, height = size
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"size must be (width, height) in pixels, got {size!r}") from exc
    ok = is_int(width) and is_int(height)
    if not ok or not (16 <= width <= 4096 and 16 <= height <= 4096):
        raise InvalidInputError(f"size must be two integers in 16..4096 (pixels), got {size!r}")
    return int(width), int(height)


def _fit_view(view, aspect: float) -> tuple[float, float, float, float]:
    """``view`` widened symmetrically (never cropped) to the width / height ``aspect``."""
    x0, x1, y0, y1 = view
    w, h = x1 - x0, y1 - y0
    if w / h < aspect:
        pad = (h * aspect - w) / 2.0
        return (x0 - pad, x1 + pad, y0, y1)
    pad = (w / aspect - h) / 2.0
    return (x0, x1, y0 - pad, y1 + pad)


def _style_axes(ax, view) -> None:
    """Fix ``ax`` to the world box ``view`` (x_min, x_max, y_min, y_max) [m], already of the
    frame's aspect, at equal scale, with a 0.1 m grid and no ticks or spines."""
    ax.set_xlim(*view[:2])
    ax.set_ylim(*view[2:])
    # the limits already have the frame's aspect, so equal scaling needs no adjustment
    ax.set_aspect("equal", adjustable="box")
    ax.set_autoscale_on(False)
    # a 0.1 m grid over the whole view, for scale
    ax.set_xticks(np.arange(np.ceil(view[0] * 10), np.floor(view[1] * 10) + 1) / 10)
    ax.set_yticks(np.arange(np.ceil(view[2] * 10), np.floor(view[3] * 10) + 1) / 10)
    ax.tick_params(length=0, labelbottom=False, labelleft=False)
    ax.grid(True, color="#e6e6e6", linewidth=0.6)
    ax.set_axisbelow(True)
    for spine in ax.spines.values():
        spine.set_visible(False)


def _draw_base(ax, base: np.ndarray) -> None:
    """The parts that never move: the base triangle (dotted) through the (3, 2) motor
    centres ``base`` O_i [m], the motors (dark squares) and their labels O1..O3."""
    closed = np.vstack([base, base[:1]])
    ax.plot(closed[:, 0], closed[:, 1], ls=":", color="#999999", lw=1.0, zorder=1)
    ax.plot(base[:, 0], base[:, 1], "s", color="#333333", ms=11, zorder=6)
    centroid = base.mean(axis=0)
    for i, (bx, by) in enumerate(base):
        # label on the outside of the base triangle, where the legs rarely are
        out = (base[i] - centroid) / np.linalg.norm(base[i] - centroid)
        ax.annotate(
            f"O{i + 1}",
            (bx, by),
            xytext=tuple(14.0 * out),
            va="center",
            textcoords="offset points",
            ha="center",
            fontsize=8,
            color="#333333",
        )


class Renderer:
    """A cached figure that draws frames of the robot ``p``.

    Args:
        p: the robot (its base O_i and platform size are drawn).
        size: (width, height) of the frame in pixels.
        view: (x_min, x_max, y_min, y_max) [m] to show, or None for :func:`default_view`;
            widened (never cropped) to the frame's aspect ratio, and fixed for every frame.

    ``frame(...)`` returns a (height, width, 3) uint8 RGB array; ``close()`` frees the figure.
    """

    def __init__(self, p: RRR3Params, size=(480, 480), view=None) -> None:
        # Imported here so that importing rrr3_gym does not import matplotlib.
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        if not isinstance(p, RRR3Params):
            raise InvalidInputError(f"p must be an RRR3Params, got {type(p).__name__}")
        self.p = p
        self.size = _size(size)
        width, height = self.size
        # +0.01 px: Agg truncates figsize * dpi to an int, which could lose a pixel.
        self._fig = Figure(figsize=((width + 0.01) / _DPI, (height + 0.01) / _DPI), dpi=_DPI)
        self._canvas = FigureCanvasAgg(self._fig)
        ax = self._fig.add_axes((0.0, 0.0, 1.0, 1.0))
        self.view = _fit_view(default_view(p) if view is None else _view(view), width / height)
        _style_axes(ax, self.view)
        self._ax = ax
        _draw_base(ax, p.base)
        self._add_moving_artists(ax)

    def _add_moving_artists(self, ax) -> None:
        """The empty artists :meth:`frame` updates: path, trace, links, platform, joints,
        heading tick, centre, desired point and text box (added in this order, which breaks
        ties of zorder)."""
        from matplotlib.patches import Polygon

        (self._path,) = ax.plot([], [], ls="--", color="#606060", lw=1.0, zorder=6)
        (self._trace,) = ax.plot([], [], color=_TRACE, lw=1.4, zorder=6)
        self._proximal = [
            ax.plot([], [], color=_PROXIMAL, lw=5.0, solid_capstyle="round", zorder=4)[0]
            for _ in range(3)
        ]
        self._distal = [
            ax.plot([], [], color=_DISTAL, lw=3.0, solid_capstyle="round", zorder=4)[0]
            for _ in range(3)
        ]
        self._platform = Polygon(
            np.zeros((3, 2)),
            closed=True,
            facecolor=_PLATFORM,
            alpha=0.25,
            edgecolor="#145214",
            lw=1.5,
            zorder=5,
        )
        ax.add_patch(self._platform)
        (self._joints,) = ax.plot([], [], "o", mfc="white", mec="black", ms=6, mew=1.2, zorder=7)
        (self._heading,) = ax.plot([], [], color="#145214", lw=2.0, zorder=7)
        (self._centre,) = ax.plot([], [], "o", color="black", ms=4, zorder=8)
        (self._desired,) = ax.plot([], [], "x", color=_TRACE, ms=10, mew=2.2, zorder=9)
        self._text = ax.text(
            0.02,
            0.98,
            "",
            transform=ax.transAxes,
            va="top",
            ha="left",
            family="monospace",
            fontsize=8,
            bbox={"boxstyle": "round", "facecolor": "white", "alpha": 0.85, "edgecolor": "#cccccc"},
            zorder=10,
        )

    def frame(
        self, B, C, pose, desired_path_xy=None, trace_xy=None, desired_xy=None, info_text=None
    ) -> np.ndarray:
        """Draw one frame.

        Args:
            B: (3, 2) elbow positions B_i [m] (``rrr3_gym.kinematics.leg_points``).
            C: (3, 2) platform-joint positions C_i [m].
            pose: (3,) platform pose (x, y, phi) [m, m, rad].
            desired_path_xy: (n, 2) desired path [m], or None.
            trace_xy: (n, 2) trace of P so far [m], or None.
            desired_xy: (2,) current desired point [m], or None.
            info_text: text for the top-left box, or None.

        Returns:
            (height, width, 3) uint8 RGB.
        """
        if self._fig is None:
            raise RuntimeError("Renderer is closed")
        B = _points("B", B, (3, 2))
        C = _points("C", C, (3, 2))
        pose = _points("pose", pose, (3,))
        path = _points("desired_path_xy", desired_path_xy, (), allow_empty=True)
        trace = _points("trace_xy", trace_xy, (), allow_empty=True)
        desired = (
            np.zeros((0, 2))
            if desired_xy is None
            else _points("desired_xy", desired_xy, (2,))[None]
        )
        if info_text is not None and not isinstance(info_text, str):
            raise InvalidInputError(
                f"info_text must be a str or None, got {type(info_text).__name__}"
            )

        base = self.p.base
        for i in range(3):
            self._proximal[i].set_data([base[i, 0], B[i, 0]], [base[i, 1], B[i, 1]])
            self._distal[i].set_data([B[i, 0], C[i, 0]], [B[i, 1], C[i, 1]])
        self._platform.set_xy(C)
        joints = np.vstack([B, C])
        self._joints.set_data(joints[:, 0], joints[:, 1])
        x, y, phi = pose
        tip = 0.6 * self.p.l3
        self._heading.set_data([x, x + tip * np.cos(phi)], [y, y + tip * np.sin(phi)])
        self._centre.set_data([x], [y])
        self._path.set_data(path[:, 0], path[:, 1])
        self._trace.set_data(trace[:, 0], trace[:, 1])
        self._desired.set_data(desired[:, 0], desired[:, 1])
        self._text.set_text(info_text or "")
        self._text.set_visible(bool(info_text))

        self._canvas.draw()
        rgba = np.asarray(self._canvas.buffer_rgba())
        height, width = self.size[1], self.size[0]
        assert rgba.shape[:2] == (height, width), rgba.shape  # internal: figure sizing
        return np.ascontiguousarray(rgba[..., :3])

    def close(self) -> None:
        """Free the figure (idempotent)."""
        if self._fig is not None:
            self._fig.clear()
            self._fig = None
            self._canvas = None

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def render_frame(
    p: RRR3Params,
    B,
    C,
    pose,
    desired_path_xy,
    trace_xy,
    desired_xy=None,
    size=(480, 480),
    info_text=None,
    view=None,
) -> np.ndarray:
    """One frame without keeping a :class:`Renderer` (arguments as :meth:`Renderer.frame`;
    ``size`` = (width, height) pixels). Returns (height, width, 3) uint8 RGB. For many frames
    keep a :class:`Renderer`: building the figure costs more than drawing it."""
    with Renderer(p, size, view) as renderer:
        return renderer.frame(B, C, pose, desired_path_xy, trace_xy, desired_xy, info_text)


def _non_interactive_backends() -> set[str]:
    try:
        from matplotlib.backends import BackendFilter, backend_registry

        return {b.lower() for b in backend_registry.list_builtin(BackendFilter.NON_INTERACTIVE)}
    except ImportError:  # matplotlib < 3.9
        return {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"}


_NON_INTERACTIVE = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"}


def display_available() -> bool:
    """Whether a ``"human"`` window can plausibly open, without importing matplotlib:
    False when the matplotlib backend (already chosen, or ``MPLBACKEND``) is
    non-interactive, or, on Linux and the BSDs, when neither ``DISPLAY`` nor
    ``WAYLAND_DISPLAY`` is set. :class:`HumanWindow` makes the final check."""
    backend = None
    if "matplotlib" in sys.modules:
        backend = sys.modules["matplotlib"].rcParams._get_backend_or_none()
    backend = (backend or os.environ.get("MPLBACKEND", "")).lower()
    if backend:
        return backend not in _NON_INTERACTIVE
    if sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd")):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


class HumanWindow:
    """Shows frames in an interactive matplotlib window (``render_mode="human"``).

    Args:
        title: window title.
        fps: frames per second to pace the display at, against the wall clock (a frame is
            shown no earlier than 1 / fps after the previous one; drawing time counts);
            ``None``: as fast as possible.

    Raises:
        DisplayUnavailableError: matplotlib has only a non-interactive backend (no display,
            or ``MPLBACKEND=agg``); nothing is opened.
    """

    def __init__(self, title: str = "RRR3Track", fps: float | None = None) -> None:
        import matplotlib

        backend = matplotlib.get_backend()
        if backend.lower() in _non_interactive_backends():
            raise DisplayUnavailableError(
                f"render_mode='human' needs an interactive matplotlib backend, but the backend "
                f"is {backend!r} (no display?). Use render_mode='rgb_array', or set MPLBACKEND "
                "to a GUI backend such as 'TkAgg' or 'QtAgg' on a machine with a display."
            )
        if fps is not None and not (is_real(fps) and fps > 0):
            raise InvalidInputError(f"fps must be a positive number or None, got {fps!r}")
        import matplotlib.pyplot as plt

        self._plt = plt
        self.title = title
        self.fps = fps
        self._fig = None
        self._image = None
        self._due = 0.0  # time.perf_counter() at which the next frame may be shown

    def show(self, frame: np.ndarray) -> None:
        """Display a (H, W, 3) uint8 frame, (re)opening the window if it was closed."""
        plt = self._plt
        if self._fig is None or not plt.fignum_exists(self._fig.number):
            height, width = frame.shape[:2]
            self._fig = plt.figure(self.title, figsize=(width / _DPI, height / _DPI), dpi=_DPI)
            ax = self._fig.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.set_axis_off()
            self._image = ax.imshow(frame)
            plt.show(block=False)
        else:
            self._image.set_data(frame)
        self._fig.canvas.draw_idle()
        # plt.pause runs the GUI's event loop (drawing happens there): at least 1 ms
        now = time.perf_counter()
        plt.pause(max(self._due - now, 1e-3))
        if self.fps:
            self._due = max(self._due, now) + 1.0 / self.fps

    def close(self) -> None:
        """Close the window (idempotent)."""
        if self._fig is not None:
            self._plt.close(self._fig)
            self._fig = None
            self._image = None
