"""The grid A* search: one compiled kernel serves the traditional and the improved planner.

Why compiled: a Python heap A* spends 150-270 ms on one long random512 query; the kernel below,
compiled by numba, does the same search in a few milliseconds (README, "Why numba").

The grid is padded with one ring of blocked cells so that the inner loop needs no bounds
checks: a cell (x, y) is node ``(y + 1) * stride + (x + 1)`` with ``stride = width + 2``.
Buffers live in a :class:`Workspace` and are invalidated by a search id instead of being
cleared, so a short query on a large map costs nothing for the cells it never touches.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt

SQRT2 = float(np.sqrt(2.0))

# Kernel status codes (the Python layer turns them into typed errors).
FOUND = 0
NO_PATH = 1
CANCELLED = 2

# The ``cell_cost`` of a search without inflation (the paper's planners).
NO_COST = np.zeros(0, dtype=np.float64)

# Heuristic codes.
EUCLIDEAN = 0
OCTILE = 1

# How many expansions between looks at the cancel flag: cheap, and still sub-millisecond.
_CANCEL_CHECK_EVERY = 4096

# Neighbour order: the four orthogonal steps, then the four diagonals; bit k of a move mask.
_DX = np.array([1, -1, 0, 0, 1, 1, -1, -1], dtype=np.int64)
_DY = np.array([0, 0, 1, -1, 1, -1, 1, -1], dtype=np.int64)

# Ties on f go to the node nearer the goal (the classic grid tie-break), folded into one key as
# f + TIE * h so that the heap compares one float. Its cost is bounded: a found path is at most
# TIE * h(start) longer than the search's own bound, under 1e-6 cells on a 512 x 512 map.
TIE = 1e-10


def pad_blocked(blocked: npt.NDArray[np.bool_]) -> npt.NDArray[np.uint8]:
    """The grid as flat uint8 (1 = blocked) inside a ring of blocked cells."""
    h, w = blocked.shape
    padded = np.ones((h + 2, w + 2), dtype=np.uint8)
    padded[1:-1, 1:-1] = blocked
    return padded.ravel()


def move_masks(blocked: npt.NDArray[np.bool_], corner_cutting: bool) -> npt.NDArray[np.uint8]:
    """For every padded node, bit k set when step k (``_DX[k]``, ``_DY[k]``) is allowed.

    Computed once per grid and diagonal rule, so the search loop reads one byte per node
    instead of testing up to ten neighbours. Without ``corner_cutting`` a diagonal step needs
    both orthogonal neighbours free (the paper's child-node types 1 and 2 forbidden).
    """
    h, w = blocked.shape
    free = np.zeros((h + 4, w + 4), dtype=np.bool_)  # two rings, so shifted views stay inside
    free[2:-2, 2:-2] = ~blocked
    masks = np.zeros((h + 2, w + 2), dtype=np.uint8)

    def shifted(dx: int, dy: int) -> npt.NDArray[np.bool_]:
        return free[1 + dy : h + 3 + dy, 1 + dx : w + 3 + dx]

    here = shifted(0, 0)
    for k in range(8):
        dx, dy = int(_DX[k]), int(_DY[k])
        ok = here & shifted(dx, dy)
        if k >= 4 and not corner_cutting:
            ok = ok & shifted(dx, 0) & shifted(0, dy)
        masks |= ok.astype(np.uint8) << np.uint8(k)
    return masks.ravel()


@dataclass
class Workspace:
    """Per-grid search buffers, reused across queries (one search at a time)."""

    g: npt.NDArray[np.float64]  # [cells] cost from the start
    parent: npt.NDArray[np.int32]
    state: npt.NDArray[np.int32]  # 2*id: has a g in search `id`; 2*id + 1: expanded in it
    heap_pos: npt.NDArray[np.int32]  # index in the open heap while open
    search_id: int = 0

    @classmethod
    def for_size(cls, n_nodes: int) -> Workspace:
        return cls(
            g=np.empty(n_nodes, dtype=np.float64),
            parent=np.empty(n_nodes, dtype=np.int32),
            state=np.zeros(n_nodes, dtype=np.int32),
            heap_pos=np.empty(n_nodes, dtype=np.int32),
        )

    def next_id(self) -> int:
        self.search_id += 1
        if 2 * self.search_id + 1 >= np.iinfo(np.int32).max:
            self.state[:] = 0
            self.search_id = 1
        return self.search_id

    def closed_mask(self, height: int, width: int) -> npt.NDArray[np.bool_]:
        """Cells expanded by the latest search, (height, width), for drawing."""
        closed: npt.NDArray[np.bool_] = self.state == 2 * self.search_id + 1
        return closed.reshape(height + 2, width + 2)[1:-1, 1:-1].copy()


@numba.njit(cache=True, nogil=True)
def search(
    moves: npt.NDArray[np.uint8],
    stride: int,
    start: int,
    goal: int,
    heuristic: int,
    weight: float,
    g: npt.NDArray[np.float64],
    parent: npt.NDArray[np.int32],
    state: npt.NDArray[np.int32],
    heap_pos: npt.NDArray[np.int32],
    sid: int,
    cancel: npt.NDArray[np.uint8],
    cell_cost: npt.NDArray[np.float64],
    cost_weight: float,
) -> tuple[int, int, int]:
    """A* from ``start`` to ``goal`` (padded node ids). Returns (status, expanded, generated).

    Priority f = g + weight * h, step costs 1 and sqrt(2) [cells], allowed steps from
    ``moves`` (see :func:`move_masks`). With a ``cell_cost`` per padded node (inflation; an
    empty array for none) a step onto node n costs ``step * (1 + cost_weight * cell_cost[n])``:
    never less than the step, so the heuristics stay admissible. The open list is a 4-ary
    heap with decrease-key, so a node is in it at most once and no stale entries are popped.
    Closed nodes are not reopened: exact for weight 1 with these consistent heuristics, and
    the usual bounded-suboptimal rule for weight > 1.
    """
    open_mark = 2 * sid
    closed_mark = open_mark + 1
    gy = goal // stride
    gx = goal - gy * stride
    offs = np.empty(8, dtype=np.int64)
    cost = np.empty(8, dtype=np.float64)
    for k in range(8):
        offs[k] = _DY[k] * stride + _DX[k]
        cost[k] = 1.0 if k < 4 else SQRT2
    diag_c = SQRT2 - 1.0
    hw = weight + TIE
    costed = cell_cost.shape[0] > 0

    cap = 4096
    hk = np.empty(cap, dtype=np.float64)
    hn = np.empty(cap, dtype=np.int32)
    g[start] = 0.0
    parent[start] = -1
    state[start] = open_mark
    hk[0] = 0.0
    hn[0] = start
    heap_pos[start] = 0
    size = 1
    generated = 1
    expanded = 0

    while size > 0:
        node = hn[0]
        size -= 1
        if size > 0:  # sift the last entry down from the root
            lf = hk[size]
            ln = hn[size]
            i = 0
            while True:
                c = 4 * i + 1
                if c >= size:
                    break
                m = c
                mf = hk[c]
                end = c + 4 if c + 4 <= size else size
                for j in range(c + 1, end):
                    if hk[j] < mf:
                        mf = hk[j]
                        m = j
                if mf < lf:
                    hk[i] = mf
                    t = hn[m]
                    hn[i] = t
                    heap_pos[t] = i
                    i = m
                else:
                    break
            hk[i] = lf
            hn[i] = ln
            heap_pos[ln] = i
        state[node] = closed_mark
        expanded += 1
        if node == goal:
            return FOUND, expanded, generated
        if (expanded & (_CANCEL_CHECK_EVERY - 1)) == 0 and cancel[0] != 0:
            return CANCELLED, expanded, generated

        gnode = g[node]
        ny = node // stride
        nx = node - ny * stride
        mask = moves[node]
        for k in range(8):
            if not (mask >> k) & 1:
                continue
            nb = node + offs[k]
            st = state[nb]
            if st == closed_mark:
                continue
            if costed:
                ng = gnode + cost[k] * (1.0 + cost_weight * cell_cost[nb])
            else:
                ng = gnode + cost[k]
            if st == open_mark:
                if ng >= g[nb]:
                    continue
                i = heap_pos[nb]  # decrease-key: the key only falls, so sift up from here
            else:
                if size == cap:
                    cap *= 2
                    nk = np.empty(cap, dtype=np.float64)
                    nn = np.empty(cap, dtype=np.int32)
                    nk[:size] = hk[:size]
                    nn[:size] = hn[:size]
                    hk = nk
                    hn = nn
                i = size
                size += 1
                state[nb] = open_mark
            g[nb] = ng
            parent[nb] = node
            ddx = abs(nx + _DX[k] - gx)
            ddy = abs(ny + _DY[k] - gy)
            if heuristic == EUCLIDEAN:
                hv = np.sqrt(float(ddx * ddx + ddy * ddy))
            else:
                hv = max(ddx, ddy) + diag_c * min(ddx, ddy)
            fv = ng + hw * hv
            while i > 0:
                p = (i - 1) >> 2
                pv = hk[p]
                if fv < pv:
                    hk[i] = pv
                    t = hn[p]
                    hn[i] = t
                    heap_pos[t] = i
                    i = p
                else:
                    break
            hk[i] = fv
            hn[i] = nb
            heap_pos[nb] = i
            generated += 1
    return NO_PATH, expanded, generated


@numba.njit(cache=True, nogil=True)
def trace_path(parent: npt.NDArray[np.int32], stride: int, goal: int) -> npt.NDArray[np.int64]:
    """The cell path from start to goal as (n, 2) rows of (x, y) in unpadded cells."""
    n = 1
    node = goal
    while parent[node] != -1:
        node = parent[node]
        n += 1
    out = np.empty((n, 2), dtype=np.int64)
    node = goal
    for i in range(n - 1, -1, -1):
        out[i, 0] = node % stride - 1
        out[i, 1] = node // stride - 1
        node = parent[node]
    return out
