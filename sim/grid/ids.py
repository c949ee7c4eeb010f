"""The bit layout of a cell id: which of the 12 tiles, then two lattice coordinates.

    id = tile << (2k) | i << k | j          (an unsigned 64-bit integer; k = bit_length(m + 2n))

* tile 0: the pentagon at icosahedron vertex N (i = j = 0), the only cell of that tile;
* tiles 1..5: northern diamonds 0..4, tiles 6..10: southern diamonds 0..4 (see icosahedron.py);
* tile 11: the pentagon at vertex S (i = j = 0).

Inside diamond d (tile 1 + d) the lattice point is z = (i - n) + j * omega^2, counted from the
diamond's origin vertex in units of the lattice step, where the diamond spans e1 = w = m + n*omega
and e2 = w * omega^2. A diamond holds exactly T = m^2 + mn + n^2 points, those with
0 <= s < 1 and 0 <= t < 1 in z = s*e1 + t*e2, so that every cell, including those on face edges and
the ten pentagons at diamond origins, has exactly one id. For class I grids (n = 0) this is simply
0 <= i, j < m. The layout depends only on (m, n): ids are stable across runs and versions, and at
lunar scale (m = 302,076, k = 19) every id is below 2^42, safe even as a JavaScript number.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TILE_N, TILE_S = 0, 11
MAX_COORD_BITS = 28  # keeps z * conj(w) far inside int64 and every id below 2^60


@dataclass(frozen=True)
class IdLayout:
    m: int
    n: int

    @property
    def bits(self) -> int:
        """k, the width of each lattice coordinate field."""
        return max(1, (self.m + 2 * self.n).bit_length())

    def encode(self, tile: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """(tile, i, j) int64 arrays, i already offset by +n (so i >= 0) -> uint64 ids."""
        k = self.bits
        return (
            (tile.astype(np.uint64) << np.uint64(2 * k))
            | (i.astype(np.uint64) << np.uint64(k))
            | j.astype(np.uint64)
        )

    def decode(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """uint64 ids -> (tile, i, j) as int64 (i still offset by +n)."""
        k = np.uint64(self.bits)
        mask = np.uint64((1 << self.bits) - 1)
        tile = (ids >> (k + k)).astype(np.int64)
        i = ((ids >> k) & mask).astype(np.int64)
        j = (ids & mask).astype(np.int64)
        return tile, i, j
