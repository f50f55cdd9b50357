"""The pressure solve's multigrid levels, laid out in flat arrays (host side: NumPy, built once).

Cells are coarsened by ceil(n/2) per axis until a level has at most COARSEST_CELLS cells. Every level
lives in the same flat arrays, so that one code path serves all levels:

- off[l] .. off[l+1]-1: level l's cells, its colour-0 cells ((i + j + k) even) first and its colour-1
  cells from mid[l], each colour in row-major order; a red-black half sweep is a contiguous run;
- nb[i]: the 6 neighbours (up then down, per axis), wrapped on periodic axes; the cell itself past a
  wall or along a periodic axis of one cell;
- par[i]: the parent on the next level (-1 on the coarsest); low[i] bit b: i is its parent's low child
  along b (it lies on the parent's low face b);
- kids[j - off[1]]: the children of a coarse cell j (level >= 1) on the level below, ascending (so a
  gather adds them in the order a serial scatter over the fine level would), -1 padded;
- cell[i]: the (x, y, z) index of level-0 cell i; order (shape of the grid): the flat position of each
  cell, so flat[order] is a row-major array.
"""
import numpy as np

COARSEST_CELLS = 64     # coarsen until a level has at most this many cells


def level_shapes(shape) -> list:
    """Multigrid level shapes, finest first: ceil(n/2) per axis until COARSEST_CELLS cells."""
    out = [tuple(shape)]
    while np.prod(out[-1]) > COARSEST_CELLS and max(out[-1]) > 1:
        out.append(tuple((n + 1) // 2 for n in out[-1]))
    return out


def ratios(shapes) -> list:
    """The coarsening ratio per axis below each level (2, or 1 along an axis of one cell)."""
    return [tuple(2 if n > 1 else 1 for n in s) for s in shapes]


def colourable(shape, periodic) -> bool:
    """Whether red-black holds on a level: no periodic axis of odd length > 1 (there a cell and its
    wrapped neighbour share a colour, so a half sweep is not independent cell by cell)."""
    return all(not p or n == 1 or n % 2 == 0 for p, n in zip(periodic, shape))


def flat_layout(shapes, periodic) -> dict:
    """Host arrays of the layout (see the module docstring)."""
    ratio = ratios(shapes)
    n_all = sum(int(np.prod(s)) for s in shapes)
    order = []      # per level: flat position of each row-major cell
    off, mid = [0], []
    for s in shapes:
        I = np.indices(s).reshape(3, -1)
        colour = (I[0] + I[1] + I[2]) & 1
        rank = np.empty(colour.size, np.int64)
        zero = np.flatnonzero(colour == 0)
        one = np.flatnonzero(colour == 1)
        rank[zero] = np.arange(zero.size)
        rank[one] = zero.size + np.arange(one.size)
        order.append(rank + off[-1])
        mid.append(off[-1] + zero.size)
        off.append(off[-1] + colour.size)
    nb = np.zeros((n_all, 6), np.int32)
    par = np.full(n_all, -1, np.int32)
    low = np.zeros(n_all, np.int32)
    kids = np.full((n_all, 8), -1, np.int32)
    cell = np.zeros((int(np.prod(shapes[0])), 3), np.int32)
    for l, s in enumerate(shapes):
        pos = order[l].reshape(s)
        I = np.indices(s)
        cols = []
        for b in range(3):
            for step in (1, -1):
                if periodic[b]:
                    cols.append(np.roll(pos, -step, axis=b))
                else:
                    k = np.clip(np.arange(s[b]) + step, 0, s[b] - 1)
                    cols.append(np.take(pos, k, axis=b))
        nb[pos.ravel()] = np.stack(cols, -1).reshape(-1, 6)
        if l + 1 < len(shapes):
            C = [I[a] // ratio[l][a] for a in range(3)]
            parent = order[l + 1][np.ravel_multi_index(C, shapes[l + 1]).ravel()]
            par[pos.ravel()] = parent
            bits = sum(((I[a] % ratio[l][a]) == 0).astype(np.int32) << a for a in range(3))
            low[pos.ravel()] = bits.ravel()
            child = pos.ravel()
            by = np.lexsort((child, parent))           # by parent, then ascending child
            p_sorted, c_sorted = parent[by], child[by]
            first = np.searchsorted(p_sorted, p_sorted, side="left")
            kids[p_sorted, np.arange(p_sorted.size) - first] = c_sorted
        if l == 0:
            cell[pos.ravel()] = I.reshape(3, -1).T
    return dict(off=np.array(off, np.int32), mid=np.array(mid, np.int32), nb=nb, par=par, low=low,
                kids=kids[off[1]:] if len(shapes) > 1 else kids[:1], cell=cell, order=order[0].reshape(shapes[0]),
                colourable=np.array([colourable(s, periodic) for s in shapes], np.int32),
                ratio=np.array(ratio, np.float64))
