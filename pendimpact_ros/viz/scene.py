"""
The drawing of the mechanism in the Rerun views: its sizes from the parameters, to scale.

The wall, the spring and the damper, the main mass on its rail, the pendulum's rod and
bob or the ball in its cavity, and the stops, in physical coordinates (y up); their
proportions are those of the URDF, and the stops are the URDF's own bars
(:func:`pendimpact_ros.core.geometry.stops`), fixed to the main mass: both draw one
mechanism.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import numpy.typing as npt
from pendimpact_ros.core import geometry as urdf
from pendimpact_ros.core.metrics import bare_amplitude
from pendimpact_ros.core.params import Params
import rerun as rr

FloatArray = npt.NDArray[np.float64]

# The colours of the views (matplotlib's, so that the sweep plots look alike).
BLUE = (31, 119, 180)
ORANGE = (255, 127, 14)
GREEN = (44, 160, 44)
RED = (214, 39, 40)
PURPLE = (148, 103, 189)
GREY = (90, 90, 90)
LIGHT = (170, 170, 170)
BLACK = (20, 20, 20)


def absorber_names(absorber_type: str) -> tuple[str, str]:
    """Return the titles of the absorber's coordinate and rate series."""
    if absorber_type == 'classical':
        return 'ball position y [m]', 'dy/dt [m/s]'
    if absorber_type == 'none':
        return 'absorber (none)', 'absorber rate (none)'
    return 'pendulum angle phi [rad]', 'dphi/dt [rad/s]'


def travel(params: Params) -> float:
    """Return the scale of the main mass's motion [m]: the bare structure's steady amplitude."""
    # Capped: near an undamped resonance it grows without bound.
    return min(bare_amplitude(params), 1e6)


# -- the drawing ----------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Scene:
    """
    Sizes of the drawing [m], from the parameters, and its bounds.

    The main mass is a box of ``width`` x ``height`` centred at (x, 0) under a rail; the
    spring (above) and the damper (below) join it to a wall at ``wall_x`` at rest. The
    pendulum hangs from the centre of the box; the classical absorber's cavity sits on
    top of it.
    """

    kind: str
    width: float
    height: float
    wall_x: float
    length: float          # pendulum length l [m]; 0 for the others
    bob_radius: float
    gap: float             # classical: half-width c of the cavity [m]
    stops: tuple[urdf.Bar, ...]   # in the main mass's frame (x, z up) [m]
    origin_y: float        # height of the main mass's frame above the box's centre [m]
    x_range: tuple[float, float]
    y_range: tuple[float, float]

    @staticmethod
    def of(params: Params) -> Scene:
        """Return the scene of ``params``."""
        kind = params.absorber_type
        motion = travel(params)
        if kind in ('single', 'double'):
            length = params.pendulum_length
            width, height = urdf.BODY_WIDTH * length, urdf.BODY_HEIGHT * length
            bob = urdf.BOB_RADIUS * length
            alpha = 0.0 if kind == 'single' else float(params['absorber.clearance_angle'])
            gap, origin_y = 0.0, 0.0
            bottom, top = -1.15 * length, 0.6 * height
            swing = length * math.sin(min(0.6, 2.0 * alpha + 0.3))
        elif kind == 'classical':
            length = 0.0
            gap = float(params['absorber.gap'])
            bob = urdf.BALL_RADIUS * gap
            width, height = 2.4 * (gap + bob), gap
            # The URDF's frame of the main mass is on the cavity's floor, the box's top.
            origin_y = 0.5 * height
            bottom, top = -1.0 * height, 0.5 * height + 2.6 * bob
            swing = 0.0
        else:
            length, gap, bob, origin_y = 0.0, 0.0, 0.0, 0.0
            width = height = 1.0
            bottom, top = -1.0 * height, 1.0 * height
            swing = 0.0
        spring = max(1.2 * width, 1.2 * motion)
        wall_x = -0.5 * width - spring
        right = 0.5 * width + motion + swing
        reach = max(right - wall_x, top - bottom)
        margin = 0.05 * reach
        return Scene(kind=kind, width=width, height=height, wall_x=wall_x, length=length,
                     bob_radius=bob, gap=gap, stops=urdf.stops(params), origin_y=origin_y,
                     x_range=(wall_x - margin, max(right, wall_x + reach) + margin),
                     y_range=(bottom - margin, top + margin))

    def static(self) -> dict[str, Any]:
        """Return what does not move: the wall and the rail."""
        h = self.height
        rail_y = 0.5 * h + 0.05 * h
        wall = [[self.wall_x, -0.75 * h], [self.wall_x, rail_y + 0.1 * h]]
        hatch = [[[self.wall_x, y], [self.wall_x - 0.08 * h, y - 0.08 * h]]
                 for y in np.linspace(-0.7 * h, rail_y, 7)]
        rail = [[self.wall_x, rail_y], [self.x_range[1], rail_y]]
        return {
            'wall': rr.LineStrips2D([wall, *hatch], colors=[GREY], radii=[0.02 * h]),
            'rail': rr.LineStrips2D([rail], colors=[LIGHT], radii=[0.015 * h]),
        }

    def frames(self, x: FloatArray, s: FloatArray) -> dict[str, Any]:
        """
        Return the moving parts for each frame, as lists (one item per frame).

        ``x`` [m] and ``s`` [rad or m] are the main mass's and the absorber's coordinates
        of the frames. ``stops`` holds one strip per bar of :attr:`stops` and frame.
        """
        n = len(x)
        h, w = self.height, self.width
        centres = np.stack([x, np.zeros(n)], axis=1)
        parts: dict[str, Any] = {'mass': centres}
        left = x - 0.5 * w
        # The spring: a zigzag from the wall to the box, at a quarter height above centre.
        t = np.linspace(0.0, 1.0, 26)
        zig = np.zeros_like(t)
        zig[2:-2:2], zig[3:-2:2] = 0.08 * h, -0.08 * h
        springs = []
        dampers = []
        for xl in left:
            xs = self.wall_x + t * (xl - self.wall_x)
            springs.append(np.stack([xs, 0.25 * h + zig], axis=1))
            # The damper: a cylinder fixed at the wall, a piston rod fixed to the box.
            mid = self.wall_x + 0.5 * (xl - self.wall_x)
            y0, r = -0.25 * h, 0.07 * h
            cylinder = [[self.wall_x, y0], [mid - 0.15 * h, y0], [mid - 0.15 * h, y0 + r],
                        [mid + 0.15 * h, y0 + r], [mid + 0.15 * h, y0 - r],
                        [mid - 0.15 * h, y0 - r], [mid - 0.15 * h, y0]]
            rod = [[xl, y0], [mid, y0], [mid, y0 + 0.8 * r], [mid, y0 - 0.8 * r]]
            dampers.append([cylinder, rod])
        parts['spring'] = springs
        parts['damper'] = dampers
        length = self.length
        if self.kind in ('single', 'double'):
            bob = np.stack([x + length * np.sin(s), -length * np.cos(s)], axis=1)
            parts['rod'] = [[[xi, 0.0], list(b)] for xi, b in zip(x, bob)]
            parts['bob'] = bob
        elif self.kind == 'classical':
            parts['bob'] = np.stack([x + s, np.full(n, self.origin_y + self.bob_radius)],
                                    axis=1)
        if self.stops:
            y0 = self.origin_y
            parts['stops'] = [[[[xi + bar.start[0], y0 + bar.start[1]],
                                [xi + bar.end[0], y0 + bar.end[1]]] for bar in self.stops]
                              for xi in x]
        return parts
