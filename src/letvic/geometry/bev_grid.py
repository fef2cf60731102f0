"""Bird's-eye-view grids: a metric range and a cell size, with everything else derived."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BEVGrid:
    """A regular ground-plane grid over ``[x_min, x_max) x [y_min, y_max)`` in some sensor frame.

    Rows index y, columns index x: cell (row r, col c) covers
    ``x in [x_min + c * cell_x, x_min + (c + 1) * cell_x)`` and likewise for y.
    The height range (z_min, z_max) is kept for pillar / reference-point construction.

    Attributes:
        x_min, y_min, z_min, x_max, y_max, z_max: range in metres (the SPD "point cloud range" order).
        cell_x, cell_y: cell size in metres.
    """

    x_min: float
    y_min: float
    z_min: float
    x_max: float
    y_max: float
    z_max: float
    cell_x: float
    cell_y: float

    def __post_init__(self) -> None:
        if not (self.x_max > self.x_min and self.y_max > self.y_min and self.z_max > self.z_min):
            raise ValueError(f"BEVGrid range must have max > min, got {self.point_cloud_range}")
        if self.cell_x <= 0 or self.cell_y <= 0:
            raise ValueError(f"BEVGrid cell size must be positive, got ({self.cell_x}, {self.cell_y})")
        for name, extent, cell in (("x", self.size_x, self.cell_x), ("y", self.size_y, self.cell_y)):
            n = extent / cell
            if abs(n - round(n)) > 1e-6:
                raise ValueError(f"BEVGrid {name} extent {extent} m is not a multiple of the cell {cell} m")

    @classmethod
    def from_range(cls, point_cloud_range: tuple[float, float, float, float, float, float] | list[float],
                   cell: float | tuple[float, float]) -> BEVGrid:
        """From the 6-value range ``[x_min, y_min, z_min, x_max, y_max, z_max]`` and a cell size."""
        cx, cy = (cell, cell) if np.isscalar(cell) else cell  # type: ignore[misc]
        r = [float(v) for v in point_cloud_range]
        if len(r) != 6:
            raise ValueError(f"point_cloud_range needs 6 values, got {len(r)}")
        return cls(*r, float(cx), float(cy))

    @property
    def point_cloud_range(self) -> tuple[float, float, float, float, float, float]:
        return (self.x_min, self.y_min, self.z_min, self.x_max, self.y_max, self.z_max)

    @property
    def size_x(self) -> float:
        return self.x_max - self.x_min

    @property
    def size_y(self) -> float:
        return self.y_max - self.y_min

    @property
    def width(self) -> int:
        """Number of columns (cells along x)."""
        return int(round(self.size_x / self.cell_x))

    @property
    def height(self) -> int:
        """Number of rows (cells along y)."""
        return int(round(self.size_y / self.cell_y))

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) = (H, W)."""
        return (self.height, self.width)

    def with_cell(self, cell: float | tuple[float, float]) -> BEVGrid:
        """The same range at another resolution."""
        return BEVGrid.from_range(self.point_cloud_range, cell)

    def metres_to_cells(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) metric x, y -> (N, 2) continuous (col, row) coordinates; cell centres are at k + 0.5."""
        xy = np.asarray(xy, dtype=np.float64)
        return np.stack([(xy[:, 0] - self.x_min) / self.cell_x, (xy[:, 1] - self.y_min) / self.cell_y], axis=1)

    def cells_to_metres(self, colrow: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`metres_to_cells`: (N, 2) continuous (col, row) -> (N, 2) metric x, y."""
        cr = np.asarray(colrow, dtype=np.float64)
        return np.stack([cr[:, 0] * self.cell_x + self.x_min, cr[:, 1] * self.cell_y + self.y_min], axis=1)

    def cell_index(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Integer (row, col) of the cell containing each point and a bool mask of points inside the grid."""
        cr = np.floor(self.metres_to_cells(xy)).astype(np.int64)
        inside = (cr[:, 0] >= 0) & (cr[:, 0] < self.width) & (cr[:, 1] >= 0) & (cr[:, 1] < self.height)
        return cr[:, 1], cr[:, 0], inside

    def cell_centres(self) -> np.ndarray:
        """(H, W, 2) metric x, y of every cell centre."""
        cols = self.x_min + (np.arange(self.width) + 0.5) * self.cell_x
        rows = self.y_min + (np.arange(self.height) + 0.5) * self.cell_y
        xx, yy = np.meshgrid(cols, rows)
        return np.stack([xx, yy], axis=-1)

    def normalize(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) metric x, y -> (N, 2) in [0, 1] over the range (the paper's pseudo-image u, v)."""
        xy = np.asarray(xy, dtype=np.float64)
        return np.stack([(xy[:, 0] - self.x_min) / self.size_x, (xy[:, 1] - self.y_min) / self.size_y], axis=1)

    def contains(self, xyz: np.ndarray) -> np.ndarray:
        """(N,) bool: points (N, >=3) inside the full 3-D range (max exclusive)."""
        p = np.asarray(xyz)
        return (
            (p[:, 0] >= self.x_min) & (p[:, 0] < self.x_max)
            & (p[:, 1] >= self.y_min) & (p[:, 1] < self.y_max)
            & (p[:, 2] >= self.z_min) & (p[:, 2] < self.z_max)
        )
