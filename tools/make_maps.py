"""Generate the built-in map scenes' occupancy grids (``office``, ``maze``, ``warehouse``).

Writes ``cbf_ompl/geometry/scenes/<name>.pgm`` and ``<name>.yaml`` in the ROS
``map_server`` format (free 254, occupied 0, unknown 205, as ``map_saver``
writes them). Deterministic: the maze comes from a fixed seed. Run from the
repository root::

    python tools/make_maps.py
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from PIL import Image

FREE, OCCUPIED, UNKNOWN = 254, 0, 205
YAML = """image: {image}
resolution: {resolution}
origin: [0.0, 0.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
"""


class Canvas:
    """A grid addressed in metres, y up; written as an image, row 0 on top."""

    def __init__(self, width: float, height: float, resolution: float, fill: int) -> None:
        self.s = resolution
        self.pixels = np.full((round(height / resolution), round(width / resolution)), fill, dtype=np.uint8)

    def _index(self, v: float) -> int:
        return int(round(v / self.s))

    def rect(self, x0: float, y0: float, x1: float, y1: float, value: int = OCCUPIED) -> None:
        """Fill the cells of ``[x0, x1] x [y0, y1]``."""
        rows = self.pixels.shape[0]
        c0, c1 = self._index(x0), self._index(x1)
        r0, r1 = self._index(y0), self._index(y1)
        self.pixels[rows - r1 : rows - r0, c0:c1] = value

    def disc(self, cx: float, cy: float, radius: float, value: int = OCCUPIED) -> None:
        """Fill the cells whose centre lies in the disc."""
        rows, cols = self.pixels.shape
        x = (np.arange(cols) + 0.5) * self.s
        y = (rows - np.arange(rows) - 0.5) * self.s
        inside = (x[None, :] - cx) ** 2 + (y[:, None] - cy) ** 2 <= radius * radius
        self.pixels[inside] = value

    def write(self, directory: Path, name: str) -> None:
        Image.fromarray(self.pixels, mode="L").save(directory / f"{name}.pgm")
        (directory / f"{name}.yaml").write_text(YAML.format(image=f"{name}.pgm", resolution=self.s))


def office() -> Canvas:
    """20 m x 15 m at 5 cm: seven rooms off a corridor, 1.3 m doorways, furniture, unknown outside."""
    c = Canvas(20.0, 15.0, 0.05, UNKNOWN)
    c.rect(0.5, 0.5, 19.5, 14.5, OCCUPIED)  # exterior walls, 0.15 m
    c.rect(0.65, 0.65, 19.35, 14.35, FREE)
    c.rect(0.65, 6.4, 19.35, 6.5)  # corridor walls
    c.rect(0.65, 8.5, 19.35, 8.6)
    for x in (5.0, 10.0, 15.0):  # south rooms
        c.rect(x - 0.05, 0.65, x + 0.05, 6.4)
    for x in (7.0, 13.0):  # north rooms
        c.rect(x - 0.05, 8.6, x + 0.05, 14.35)
    # Doorways of 1.3 m: a 0.5 m robot keeps 0.4 m to spare inside the cover.
    for x in (2.2, 7.0, 12.0, 17.0):  # into the corridor
        c.rect(x, 6.4, x + 1.3, 6.5, FREE)
    for x in (3.0, 9.5, 15.3):
        c.rect(x, 8.5, x + 1.3, 8.6, FREE)
    c.rect(9.95, 2.0, 10.05, 3.3, FREE)  # a door between two south rooms
    c.rect(6.95, 11.0, 7.05, 12.3, FREE)  # and between two north rooms
    # Furniture: desks, a round table, shelves, a column in the corridor.
    for x0, y0 in ((1.2, 3.5), (6.0, 1.2), (6.0, 4.0), (11.0, 4.2), (16.2, 1.4), (16.2, 4.0)):
        c.rect(x0, y0, x0 + 1.4, y0 + 0.7)
    c.disc(12.5, 2.0, 0.5)
    c.disc(3.5, 11.5, 0.6)
    c.rect(0.65, 13.7, 4.5, 14.35)  # shelf along the north wall
    c.rect(8.0, 12.0, 9.6, 12.8)
    c.rect(10.5, 9.5, 11.3, 10.3)
    c.rect(14.0, 12.6, 15.5, 13.4)
    c.rect(17.8, 9.2, 18.6, 11.6)
    c.disc(10.0, 7.5, 0.2)  # a column in the corridor
    return c


def maze(cells: int = 8, pitch: float = 1.25, wall: float = 0.1, seed: int = 7) -> Canvas:
    """A perfect maze of ``cells`` x ``cells`` corridors (depth-first, fixed seed) in a 10 m box."""
    size = cells * pitch
    c = Canvas(size, size, 0.05, FREE)
    rng = np.random.default_rng(seed)
    open_east = np.zeros((cells, cells), dtype=bool)
    open_north = np.zeros((cells, cells), dtype=bool)
    seen = np.zeros((cells, cells), dtype=bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    while stack:
        i, j = stack[-1]
        nbrs = [(i + di, j + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
                if 0 <= i + di < cells and 0 <= j + dj < cells and not seen[i + di, j + dj]]
        if not nbrs:
            stack.pop()
            continue
        ni, nj = nbrs[int(rng.integers(len(nbrs)))]
        if ni != i:
            open_east[min(i, ni), j] = True
        else:
            open_north[i, min(j, nj)] = True
        seen[ni, nj] = True
        stack.append((ni, nj))
    h = wall / 2
    c.rect(0.0, 0.0, size, wall)
    c.rect(0.0, size - wall, size, size)
    c.rect(0.0, 0.0, wall, size)
    c.rect(size - wall, 0.0, size, size)
    for i in range(cells):
        for j in range(cells):
            x, y = (i + 1) * pitch, (j + 1) * pitch
            if i < cells - 1 and not open_east[i, j]:
                c.rect(x - h, y - pitch - h, x + h, y + h)
            if j < cells - 1 and not open_north[i, j]:
                c.rect(x - pitch - h, y - h, x + h, y + h)
    return c


def warehouse() -> Canvas:
    """30 m x 20 m at 5 cm: rack rows, and a loading bay behind one 1.2 m door; unknown outside."""
    c = Canvas(30.0, 20.0, 0.05, UNKNOWN)
    c.rect(0.5, 0.5, 29.5, 19.5, OCCUPIED)  # exterior walls, 0.15 m
    c.rect(0.65, 0.65, 29.35, 19.35, FREE)
    # Rack rows (1 m deep) with 2.5 m aisles and a cross aisle at mid-height.
    for x0 in (3.5, 7.0, 10.5, 14.0, 17.5):
        c.rect(x0, 2.5, x0 + 1.0, 8.5)
        c.rect(x0, 11.0, x0 + 1.0, 17.5)
    c.disc(9.0, 10.0, 0.3)  # a column in the cross aisle
    c.disc(16.0, 10.0, 0.3)
    # The partition of the loading bay: 0.15 m thick, one door of 1.2 m.
    # A 0.5 m robot keeps 0.35 m to spare in it.
    c.rect(21.5, 0.65, 21.65, 19.35)
    c.rect(21.5, 16.0, 21.65, 17.2, FREE)
    # Pallets in the bay; the goal sits in its south-east corner.
    for x0, y0 in ((23.5, 12.0), (26.5, 12.0), (23.5, 7.0), (26.0, 7.5)):
        c.rect(x0, y0, x0 + 1.2, y0 + 1.2)
    return c


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "cbf_ompl" / "geometry" / "scenes")
    args = parser.parse_args()
    office().write(args.out, "office")
    maze().write(args.out, "maze")
    warehouse().write(args.out, "warehouse")


if __name__ == "__main__":
    main()
