"""A bounding volume hierarchy over triangles, built in NumPy for the canvas's ray casts (canvas.py
walks it in kernels, nearest child first, with a small stack).

Nodes are stored depth first: an inner node's first child is the next node and `a` holds its
second child; a leaf (`n` > 0) holds triangles a .. a + n - 1 of `order`. Each split halves the
triangles at the median of their centroids along the axis where the centroids spread most, so the
depth is about log2(F / LEAF) + 1 and the walk's stack never holds more than the depth.
"""
import numpy as np

LEAF = 4                # triangles in a leaf at most
PAD = 1e-3              # m: every node's box grows this much each way (a flat triangle's box has no
                        # thickness, and a ray's f32 entry and exit through it can cross: a pinhole)
MAX_DEPTH = 40          # the walk's stack (canvas.STACK) must hold this many nodes


def build(tris):
    """tris (F, 3, 3) -> dict of lo (N, 3), hi (N, 3), a (N,), n (N,) and order (F,), the triangles'
    indices in leaf order; and depth, the longest root-to-leaf path."""
    tris = np.asarray(tris, float)
    lo_t, hi_t = tris.min(axis=1) - PAD, tris.max(axis=1) + PAD
    cen = tris.mean(axis=1)
    lo, hi, a, n, order = [], [], [], [], []
    depth = 0
    # iterative depth-first build: (indices, parent slot to patch with this node's index, level)
    stack = [(np.arange(len(tris)), None, 1)]
    while stack:
        idx, patch, level = stack.pop()
        depth = max(depth, level)
        node = len(lo)
        if patch is not None:
            a[patch] = node
        lo.append(lo_t[idx].min(axis=0))
        hi.append(hi_t[idx].max(axis=0))
        if len(idx) <= LEAF:
            a.append(len(order))
            n.append(len(idx))
            order.extend(idx.tolist())
            continue
        c = cen[idx]
        axis = int(np.argmax(c.max(axis=0) - c.min(axis=0)))
        s = idx[np.argsort(c[:, axis], kind="stable")]
        half = len(s) // 2
        a.append(-1)                      # patched when the second child is made
        n.append(0)
        # the first child must come next: push the second child first
        stack.append((s[half:], node, level + 1))
        stack.append((s[:half], None, level + 1))
    if depth > MAX_DEPTH:
        raise ValueError(f"the canvas's triangle hierarchy is {depth} deep, more than {MAX_DEPTH}")
    return {"lo": np.array(lo), "hi": np.array(hi), "a": np.array(a, np.int32), "n": np.array(n, np.int32),
            "order": np.array(order, np.int64), "depth": depth}
