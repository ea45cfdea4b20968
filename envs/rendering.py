"""Drawing a planar soft-rigid robot: links, joints, silicone couplings, walls, the target ghost.

Uses matplotlib's Agg canvas, so ``rgb_array`` frames work without a display; ``human`` shows the
same figure in a matplotlib window when an interactive backend is available.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .multibody import MultibodyModel

__all__ = ["Renderer"]

_LINK = "#2b3a55"
_SILICONE = "#e07a5f"
_WALL = "#3d405b"
_GHOST = "#81b29a"


class Renderer:
    """Draws states of ``model`` into ``size`` x ``size`` RGB frames (uint8, (H, W, 3))."""

    def __init__(self, model: MultibodyModel, size: int = 480, title: str = "") -> None:
        import matplotlib
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        _ = matplotlib
        self.model = model
        self.size = size
        self.fig = Figure(figsize=(size / 100, size / 100), dpi=100)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes((0, 0, 1, 1))
        reach = self._reach()
        self.ax.set_xlim(-1.1 * reach, 1.1 * reach)
        self.ax.set_ylim(-1.1 * reach, 1.1 * reach)
        self.ax.set_aspect("equal")
        self.ax.axis("off")
        self.title = title
        n = model.n
        width = 6.0
        self.ghost_lines = [
            self.ax.plot([], [], color=_GHOST, lw=width, alpha=0.25, solid_capstyle="round")[0]
            for _ in range(n)
        ]
        self.silicone = []
        from matplotlib.patches import Polygon

        for _ in model.couplings:
            patch = Polygon(np.zeros((4, 2)), closed=True, color=_SILICONE, alpha=0.35, lw=0)
            self.ax.add_patch(patch)
            self.silicone.append(patch)
        self.links = [
            self.ax.plot([], [], color=_LINK, lw=width, solid_capstyle="round")[0] for _ in range(n)
        ]
        self.joints = self.ax.plot([], [], "o", color="white", mec=_LINK, mew=2, ms=7)[0]
        for wall in model.walls:
            ang = wall.angle
            r0, r1 = 0.6 * wall.radius, 1.3 * wall.radius
            # The sensor face sits on the far side of the stop, along the ray at its angle.
            off = wall.side * 0.05 * reach
            nx, ny = -np.sin(ang) * off, np.cos(ang) * off
            self.ax.plot(
                [r0 * np.cos(ang) + nx, r1 * np.cos(ang) + nx],
                [r0 * np.sin(ang) + ny, r1 * np.sin(ang) + ny],
                color=_WALL,
                lw=10,
                solid_capstyle="butt",
            )
        self.ax.plot([0], [0], "s", color=_WALL, ms=12)
        self.text = self.ax.text(
            0.02, 0.97, "", transform=self.ax.transAxes, va="top", family="monospace", fontsize=9
        )
        self._window = None

    def _reach(self) -> float:
        length = np.array(self.model.length)
        best = 0.0
        for i in range(self.model.n):
            total, k = 0.0, i
            while k >= 0:
                total += length[k]
                k = self.model.parent[k]
            best = max(best, total)
        return best

    def frame(
        self, q: NDArray, ghost_q: NDArray | None = None, label: str = ""
    ) -> NDArray[np.uint8]:
        """An RGB frame (size, size, 3) of the pose ``q`` (n,) with the ``ghost_q`` pose faint."""
        self._draw(q, ghost_q, label)
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()

    def _draw(self, q: NDArray, ghost_q: NDArray | None, label: str) -> None:
        pts = self.model.forward_kinematics(q)  # (n, 2, 2)
        for i, line in enumerate(self.links):
            line.set_data(pts[i, :, 0], pts[i, :, 1])
        self.joints.set_data(pts[:, 0, 0], pts[:, 0, 1])
        for patch, e in zip(self.silicone, self.model.couplings):
            if e.links is None:
                continue
            i, j = e.links
            patch.set_xy(np.array([pts[i, 0], pts[i, 1], pts[j, 1], pts[j, 0]]))
        if ghost_q is not None and np.all(np.isfinite(ghost_q)):
            g = self.model.forward_kinematics(ghost_q)
            for i, line in enumerate(self.ghost_lines):
                line.set_data(g[i, :, 0], g[i, :, 1])
        self.text.set_text((self.title + "\n" if self.title else "") + label)

    def show(
        self, q: NDArray, ghost_q: NDArray | None = None, label: str = "", fps: float = 30
    ) -> None:
        """Draw into an interactive matplotlib window (``render_mode="human"``)."""
        import matplotlib.pyplot as plt

        if self._window is None:
            self._window = plt.figure(figsize=(self.size / 100, self.size / 100))
            self._image = self._window.add_axes((0, 0, 1, 1))
            self._image.axis("off")
            self._artist = self._image.imshow(self.frame(q, ghost_q, label))
            plt.show(block=False)
        else:
            self._artist.set_data(self.frame(q, ghost_q, label))
        self._window.canvas.draw_idle()
        plt.pause(1.0 / fps)

    def close(self) -> None:
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window)
            self._window = None
