"""Upper bounds on Q_mu that let the search skip exact hulls without changing its argmax.

For any unit direction u, a ball of radius Q inside the wrench hull needs h(u) = max_w u . w >= Q,
so min over any set of directions of h(u) bounds Q from above, and a value <= 0 proves the grasp is
not force-closed. The bounds differ only in where the directions come from.

`transferred_facet_bounds` is the tight one. Each facet of an anchor grasp's hull is spanned by six
wrenches, each named by (contact slot, cone edge). A candidate grasp that replaces the anchor's
faces by neighbouring ones has wrenches with the same names; the hyperplane through the six
same-named wrenches is, for a neighbour, nearly one of the candidate's own facets. The facets
may also come from another candidate near the same anchor (its slots carry the same names). The
kernel walks the facets it is given, most binding first, and stops as soon as the bound is low
enough to decide the candidate; the facet that decided one candidate is walked first for the next,
so most candidates cost one or two 6x6 solves.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np

# fast-math without the no-NaN / no-inf assumptions: the kernels use infinities as sentinels
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}

_SOURCES: dict[str, tuple[Callable[..., Any], dict[str, Any]]] = {}
_COMPILED: dict[str, Any] = {}


def _kernel(**options: Any) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """A numba kernel compiled when first called: importing numba costs about 0.15 s, and
    commands that never bound a grasp (`graspkit plugins`, `--help`) should not pay it."""

    def register(fn: Callable[..., Any]) -> Callable[..., Any]:
        _SOURCES[fn.__name__] = (fn, options)

        @functools.wraps(fn)
        def call(*args: Any) -> Any:
            if not _COMPILED:
                _compile()
            return _COMPILED[fn.__name__](*args)

        return call

    return register


def _compile() -> None:
    """Turn every kernel into a numba dispatcher (cached on disk), and make the module's globals
    the dispatchers, so kernels calling kernels are compiled against each other."""
    from graspkit.lean import njit  # numba's; cached kernels load without its compiler set-up

    for name, (fn, options) in _SOURCES.items():
        _COMPILED[name] = globals()[name] = njit(cache=True, nogil=True, **options)(fn)


@_kernel(fastmath=_FAST)
def _solve6(a: np.ndarray, x: np.ndarray) -> bool:
    """Solve a x = 1 in place by Gaussian elimination with partial pivoting; False if singular."""
    n = 6
    b = np.ones(n)
    for col in range(n):
        piv = col
        big = abs(a[col, col])
        for r in range(col + 1, n):
            if abs(a[r, col]) > big:
                big = abs(a[r, col])
                piv = r
        if big < 1e-13:
            return False
        if piv != col:
            for c in range(n):
                tmp = a[col, c]
                a[col, c] = a[piv, c]
                a[piv, c] = tmp
            tmp = b[col]
            b[col] = b[piv]
            b[piv] = tmp
        for r in range(col + 1, n):
            f = a[r, col] / a[col, col]
            if f != 0.0:
                for c in range(col, n):
                    a[r, c] -= f * a[col, c]
                b[r] -= f * b[col]
    for r in range(n - 1, -1, -1):
        s = b[r]
        for c in range(r + 1, n):
            s -= a[r, c] * x[c]
        x[r] = s / a[r, r]
    return True


@_kernel(fastmath=_FAST)
def transferred_facet_bounds(
    wrenches: np.ndarray,
    rows: np.ndarray,
    first: np.ndarray,
    then: np.ndarray,
    decide: np.ndarray,
    move_to_front: bool = True,
) -> np.ndarray:
    """Upper bounds on Q for candidate grasps, from facets transferred to each.

    wrenches (F, k, 6) per-face primitive wrenches; rows (P, m) candidate faces in the anchor's
    slot order; first (T1, 6) then (T2, 6) the facets to walk, as flat indices slot * k + edge,
    most binding first; decide (P,) stop a candidate's walk once its bound is below this value.
    Any subset of facets gives a valid (if looser) bound; inf when no facet applies.
    `move_to_front` False walks every candidate in the given order (the old walk, for benchmarks).
    """
    n_rows, m = rows.shape
    k = wrenches.shape[1]
    n = m * k
    out = np.empty(n_rows)
    pts = np.empty((n, 6))
    a = np.empty((6, 6))
    x = np.empty(6)
    n_first = first.shape[0]
    order = np.arange(n_first + then.shape[0])
    for p in range(n_rows):
        for s in range(m):
            f = rows[p, s]
            for e in range(k):
                for c in range(6):
                    pts[s * k + e, c] = wrenches[f, e, c]
        best = np.inf
        for pos in range(order.shape[0]):
            t = order[pos]
            for i in range(6):
                j = first[t, i] if t < n_first else then[t - n_first, i]
                for c in range(6):
                    a[i, c] = pts[j, c]
            if not _solve6(a, x):
                continue
            norm = 0.0
            for c in range(6):
                norm += x[c] * x[c]
            norm = np.sqrt(norm)
            hi = -np.inf
            lo = np.inf
            for j in range(n):
                d = 0.0
                for c in range(6):
                    d += pts[j, c] * x[c]
                if d > hi:
                    hi = d
                if d < lo:
                    lo = d
            value = min(hi, -lo) / norm
            if value < best:
                best = value
                if best < decide[p]:
                    if not move_to_front:
                        break
                    # move to front: the facet that decided this candidate is likely to decide
                    # the similar ones after it (about half the solves; the bound of an
                    # undecided candidate is the minimum over all facets, whatever the order)
                    for q in range(pos, 0, -1):
                        order[q] = order[q - 1]
                    order[0] = t
                    break
        out[p] = best
    return out


@_kernel()
def gathered_support_bound(support: np.ndarray, index: np.ndarray) -> np.ndarray:
    """min over directions d of max over slots s of support[index[p, s], d], for every row p."""
    n_rows, m = index.shape
    n_dirs = support.shape[1]
    out = np.empty(n_rows)
    for p in range(n_rows):
        best = np.inf
        for d in range(n_dirs):
            hi = support[index[p, 0], d]
            for s in range(1, m):
                v = support[index[p, s], d]
                if v > hi:
                    hi = v
            if hi < best:
                best = hi
        out[p] = best
    return out


@_kernel()
def separated(wrench_sets: np.ndarray, tol: float, iterations: int = 64) -> np.ndarray:
    """True where a direction u with max_w u . w < -tol proves the origin outside the hull.

    Frank-Wolfe towards the hull point nearest the origin: every iterate x that has all
    wrenches strictly on its far side (w . x > tol |x|) separates the origin. Grasps whose origin
    is inside or close are left undecided (False) for the exact hull.
    """
    n_sets, n, _ = wrench_sets.shape
    out = np.zeros(n_sets, dtype=np.bool_)
    x = np.empty(6)
    for b in range(n_sets):
        w = wrench_sets[b]
        best, first = np.inf, 0
        for i in range(n):
            d = 0.0
            for c in range(6):
                d += w[i, c] * w[i, c]
            if d < best:
                best, first = d, i
        for c in range(6):
            x[c] = w[first, c]
        for _ in range(iterations):
            xx = 0.0
            for c in range(6):
                xx += x[c] * x[c]
            norm = np.sqrt(xx)
            if norm <= tol:
                break
            lo, arg = np.inf, 0
            for i in range(n):
                d = 0.0
                for c in range(6):
                    d += w[i, c] * x[c]
                if d < lo:
                    lo, arg = d, i
            if lo > tol * norm:
                out[b] = True
                break
            # exact line search on the segment x -> w[arg]
            dd, dx = 0.0, 0.0
            for c in range(6):
                diff = w[arg, c] - x[c]
                dd += diff * diff
                dx += diff * x[c]
            if dd <= 0.0:
                break
            gamma = min(1.0, max(0.0, -dx / dd))
            if gamma == 0.0:
                break
            for c in range(6):
                x[c] += gamma * (w[arg, c] - x[c])
    return out


def support_bound(wrench_sets: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """min over directions u of max_w u . w, for wrench sets (B, n, 6) -> (B,)."""
    return np.einsum("bnc,dc->bnd", wrench_sets, directions).max(axis=1).min(axis=1)


def fixed_directions() -> np.ndarray:
    """The 12 signed coordinate axes and the 64 sign patterns of 6D, normalised."""
    axes = np.concatenate([np.eye(6), -np.eye(6)])
    signs = np.array(np.meshgrid(*[[-1.0, 1.0]] * 6, indexing="ij")).reshape(6, -1).T / np.sqrt(6)
    return np.concatenate([axes, signs])
