"""An offscreen picture of the arm (matplotlib's Agg canvas: no display, no GPU), for
`render_mode="rgb_array"` and so for Gymnasium's RecordVideo."""

from __future__ import annotations

import numpy as np

from bpm_control.models.scene import WORKSPACE_X, WORKSPACE_Y

FRAME_SIZE = (480, 480)  # height, width in pixels
DPI = 100


def render_frame(
    points: np.ndarray,
    target: np.ndarray,
    object_position: np.ndarray | None = None,
    faulty: np.ndarray | None = None,
    size: tuple[int, int] = FRAME_SIZE,
    caption: str | None = None,
) -> np.ndarray:
    """An RGB image (uint8, size + (3,)) of the arm as the polyline through `points` (joint origins
    from the base to the hand, world frame), the table's workspace, the target and the object;
    the link a joint in `faulty` (bool per joint) moves is drawn red; `caption` written at the top."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    h, w = size
    fig = Figure(figsize=(w / DPI, h / DPI), dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    x0, x1 = -0.1, WORKSPACE_X[1] + 0.05
    y0, y1 = WORKSPACE_Y[0] - 0.1, WORKSPACE_Y[1] + 0.1
    xx, yy = np.meshgrid([x0, x1], [y0, y1])
    ax.plot_surface(xx, yy, np.zeros_like(xx), color="0.85", alpha=0.6)
    for i in range(len(points) - 1):  # segment i is link i, moved by joint i (segment 0: the base post)
        bad = faulty is not None and 1 <= i <= len(faulty) and bool(faulty[i - 1])
        ax.plot(*points[i : i + 2].T, color="tab:red" if bad else "tab:blue", linewidth=4)
    ax.scatter(*points[:-1].T, color="black", s=12)
    ax.scatter(*target, color="tab:green", s=60, marker="x")
    if object_position is not None:
        ax.scatter(*object_position, color="tab:orange", s=80, marker="s")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_zlim(0.0, 0.6)
    ax.set_box_aspect((x1 - x0, y1 - y0, 0.6))
    ax.view_init(elev=20, azim=-60)
    ax.set_axis_off()
    if caption:
        fig.text(0.03, 0.97, caption, fontsize=13, va="top", ha="left")
    canvas.draw()
    image = np.asarray(canvas.buffer_rgba())[..., :3].copy()
    return image
