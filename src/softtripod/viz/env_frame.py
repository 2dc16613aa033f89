"""Frames of the tripod for the Gymnasium environments: an RGB array of the robot and its target.

Plants with a mesh (FEM, reduced) are drawn by :func:`~softtripod.viz.render.draw_tripod`; the
element-free and nominal plants, which have none, as a skeleton: the servo axes, the arms
(25 mm, turned by u from the kit's rest pose, pointing outwards), a straight line from each arm
tip to P, and the top point. The reference is a red cross, P's recent path a thin line.

Units: mm and rad; axes in the robot frame (y up).
"""

from __future__ import annotations

import numpy as np

from ..model.frame import MOTOR_AZIMUTHS_RAD, motor_positions

__all__ = ["FrameRenderer", "ARM_LENGTH_MM"]

#: Servo arm length, mm (the kit's horn, NOTES.md).
ARM_LENGTH_MM = 25.0


def arm_tips(u) -> np.ndarray:
    """Positions of the three arm tips (mm, (3, 3)) for arm angles ``u`` (rad from the rest pose,
    positive up; at rest the arms are horizontal, pointing outwards)."""
    u = np.asarray(u, float)
    phi = np.asarray(MOTOR_AZIMUTHS_RAD)
    radial = np.column_stack([np.cos(phi), np.zeros(3), np.sin(phi)])
    up = np.array([0.0, 1.0, 0.0])
    return motor_positions() + ARM_LENGTH_MM * (np.cos(u)[:, None] * radial
                                                + np.sin(u)[:, None] * up)


class FrameRenderer:
    """Draws frames into a reused matplotlib figure (Agg, or the user's GUI backend for "human").

    Parameters
    ----------
    size_px : (int, int)
        Width and height of a frame, pixels.
    tripod : Tripod, optional
        The FEM tripod, to draw its mesh (with node positions given to :meth:`draw`).
    human : bool
        Draw into a window (``pyplot`` figure, interactive mode) instead of an off-screen canvas.
    """

    def __init__(self, size_px=(480, 480), tripod=None, human: bool = False):
        self.size_px = size_px
        self.tripod = tripod
        self.human = human
        self._fig = None

    def _figure(self):
        if self._fig is None:
            dpi = 100
            size = (self.size_px[0] / dpi, self.size_px[1] / dpi)
            if self.human:
                import matplotlib.pyplot as plt
                with plt.ion():
                    self._fig = plt.figure(figsize=size, dpi=dpi)
            else:
                from matplotlib.backends.backend_agg import FigureCanvasAgg
                from matplotlib.figure import Figure
                self._fig = Figure(figsize=size, dpi=dpi)
                FigureCanvasAgg(self._fig)
            self._ax = self._fig.add_subplot(projection="3d")
        return self._fig, self._ax

    def draw(self, P, u, reference=None, trail=None, x_nodes=None, title: str | None = None
             ) -> np.ndarray:
        """Draw one frame; returns it as uint8 RGB, shape (height, width, 3).

        Parameters
        ----------
        P : array_like, shape (3,)
            Top point, mm.
        u : array_like, shape (3,)
            Applied arm angles, rad.
        reference : array_like, shape (3,), optional
            Target, mm.
        trail : array_like, shape (n, 3), optional
            Recent positions of P, mm.
        x_nodes : ndarray, shape (N, 3), optional
            Node positions of the FEM tripod (drawn when a tripod was given).
        title : str, optional
            Title of the frame.
        """
        fig, ax = self._figure()
        ax.cla()
        P = np.asarray(P, float)
        limits = ((-60.0, 60.0), (-20.0, 80.0), (-60.0, 60.0))
        if self.tripod is not None and x_nodes is not None:
            from .render import draw_tripod
            draw_tripod(ax, self.tripod, x_nodes, u, limits_mm=limits)
        else:
            base = motor_positions()
            tips = arm_tips(u)
            for m, t in zip(base, tips):
                ax.plot(*zip(m, t), color="tab:orange", lw=4)
                ax.plot(*zip(t, P), color="tab:blue", lw=3)
            ax.scatter(*base.T, color="k", s=30)
            ax.scatter(*P, color="tab:blue", s=40)
            ax.set_xlim(*limits[0])
            ax.set_ylim(*limits[1])
            ax.set_zlim(*limits[2])
            ax.set_xlabel("x (mm)")
            ax.set_ylabel("y (mm)")
            ax.set_zlabel("z (mm)")
        if trail is not None and len(trail) > 1:
            trail = np.asarray(trail, float)
            ax.plot(trail[:, 0], trail[:, 1], trail[:, 2], color="tab:blue", lw=0.8)
        if reference is not None:
            ax.scatter(*np.asarray(reference, float), color="tab:red", marker="x", s=60)
        ax.view_init(elev=20.0, azim=-60.0, vertical_axis="y")
        if title:
            ax.set_title(title, fontsize=9)
        fig.canvas.draw()
        if self.human:
            fig.canvas.flush_events()
        rgba = np.asarray(fig.canvas.buffer_rgba())
        return np.ascontiguousarray(rgba[..., :3], dtype=np.uint8)

    def close(self) -> None:
        """Release the figure (closing the window in "human" mode)."""
        if self._fig is not None and self.human:
            import matplotlib.pyplot as plt
            plt.close(self._fig)
        self._fig = None
