"""Maps drawn as free rectangles carved out of unknown space, as a drawn floor plan would be.

Edges round to the nearest cell: a rectangle whose edges lie on the 0.05 m grid keeps its width
exactly (the narrow suite's do), one centred off it may lose a cell.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from guide_env.maps import OccupancyGrid

RESOLUTION = 0.05  # m per cell of every generated map


class Canvas:
    """Carves free rectangles (m) out of unknown space: walls are whatever borders free cells."""

    def __init__(self, width: float, height: float, resolution: float = RESOLUTION) -> None:
        self.res = resolution
        self.free = np.zeros((round(height / resolution), round(width / resolution)), dtype=bool)
        self.occupied = np.zeros_like(self.free)

    def _slices(self, x0: float, x1: float, y0: float, y1: float) -> tuple[slice, slice]:
        r = self.res
        return slice(round(y0 / r), round(y1 / r)), slice(round(x0 / r), round(x1 / r))

    def carve(self, x0: float, x1: float, y0: float, y1: float) -> None:
        self.free[self._slices(x0, x1, y0, y1)] = True

    def block(self, x0: float, x1: float, y0: float, y1: float) -> None:
        s = self._slices(x0, x1, y0, y1)
        self.free[s] = False
        self.occupied[s] = True

    def grid(self) -> OccupancyGrid:
        # walls drawn as occupied, as a map_server map of a drawn plan would have them
        walls = ndimage.binary_dilation(self.free, np.ones((5, 5), bool)) & ~self.free
        return OccupancyGrid(free=self.free.copy(), occupied=self.occupied | walls, resolution=self.res)
