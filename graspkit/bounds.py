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

`cone_facets` is the exact end: the facets themselves, for three contacts, enumerated from the
structure of their cone polygons instead of asked of Qhull (the search's hulls, `quality.cone_hull`).
"""

from __future__ import annotations

import math

import numpy as np

from graspkit.kernels import kernel

# fast-math without the no-NaN / no-inf assumptions: the kernels use infinities as sentinels
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}


@kernel("boolean(float64[:, ::1], float64[::1])", fastmath=_FAST, no_cpython_wrapper=True)
def _solve6(a: np.ndarray, x: np.ndarray) -> bool:
    """Solve a x = 1 in place by Gaussian elimination with partial pivoting; False if singular.
    x holds the right-hand side as it is eliminated, then the solution (back-substituted in place)."""
    n = 6
    for c in range(n):
        x[c] = 1.0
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
            tmp = x[col]
            x[col] = x[piv]
            x[piv] = tmp
        for r in range(col + 1, n):
            f = a[r, col] / a[col, col]
            if f != 0.0:
                for c in range(col, n):
                    a[r, c] -= f * a[col, c]
                x[r] -= f * x[col]
    for r in range(n - 1, -1, -1):
        s = x[r]
        for c in range(r + 1, n):
            s -= a[r, c] * x[c]
        x[r] = s / a[r, r]
    return True


@kernel("float64(float64[:, ::1], float64[::1])", fastmath=_FAST, no_cpython_wrapper=True)
def _support(pts: np.ndarray, y: np.ndarray) -> float:
    """max_j pts[j] . y: the support value of the point set in direction y (unnormalised)."""
    hi = -np.inf
    for j in range(pts.shape[0]):
        d = 0.0
        for c in range(6):
            d += pts[j, c] * y[c]
        if d > hi:
            hi = d
    return hi


@kernel("void(float64[::1], float64[:, ::1], int64)", fastmath=_FAST, no_cpython_wrapper=True)
def _project_off(g: np.ndarray, basis: np.ndarray, rank: int) -> None:
    """Remove from g (6,) its components along the orthonormal rows basis[:rank], in place."""
    for i in range(rank):
        dot = 0.0
        for c in range(6):
            dot += g[c] * basis[i, c]
        for c in range(6):
            g[c] -= dot * basis[i, c]


@kernel(
    "float64(float64[:, ::1], float64[::1], float64, int64, float64[:, ::1], float64[:, ::1])",
    fastmath=_FAST,
    locals={"rank": "int64", "leave": "int64", "enter": "int64", "j_min": "int64"},
)
def facet_descent(
    pts: np.ndarray, start: np.ndarray, decide: float, steps: int, work: np.ndarray, lines: np.ndarray
) -> float:
    """An upper bound on Q of the point set pts (n, 6): a local minimum of facet offsets near `start`.

    In the polar polytope {y : pts y <= 1} (bounded iff the origin is inside the hull) a vertex
    is a facet of the hull, at offset 1 / |y|. From `start` scaled onto the polar's boundary,
    tight rows are added, moving along y projected off them (|y| never falls), until a vertex;
    then simplex pivots along polar edges (a facet to its neighbour across a ridge) while |y|
    grows, stopping early once the offset is below `decide`. An unbounded edge is a direction
    with every point on its far side: Q = 0. The value returned is a support value
    max_j pts[j] . u / |u| of a direction u visited, computed from the points, so it bounds Q
    whatever the pivots' rounding. `work` (n + 15, 6) and `lines` (2, n) are scratch space.
    """
    n = pts.shape[0]
    basis = work[0:6]
    inv = work[6:12]
    y = work[12]
    g = work[13]
    toward_g = work[14]
    tab = work[15 : 15 + n]
    py = lines[0]
    pg = lines[1]
    tight = np.empty(6, dtype=np.int64)
    h = -np.inf
    for j in range(n):
        d = 0.0
        for c in range(6):
            d += pts[j, c] * start[c]
        py[j] = d
        h = max(h, d)
    ss = 0.0
    for c in range(6):
        ss += start[c] * start[c]
    best = h / math.sqrt(ss)
    if not h > 0.0 or best < decide:
        return best
    for c in range(6):
        y[c] = start[c] / h
    for j in range(n):
        py[j] /= h
    # to a vertex: add every independent tight row, then move along y projected off them
    rank = 0
    for _ in range(12):
        for j in range(n):
            if (rank < 6) & (py[j] >= 1.0 - 1e-12):
                for c in range(6):
                    g[c] = pts[j, c]
                _project_off(g, basis, rank)
                gn = 0.0
                for c in range(6):
                    gn += g[c] * g[c]
                gn = math.sqrt(gn)
                if gn > 1e-9:
                    for c in range(6):
                        basis[rank, c] = g[c] / gn
                    tight[rank] = j
                    rank += 1
        if rank == 6:
            break
        # y projected off the tight rows; if y lies in their span, any direction off them grows
        # |y| (it is orthogonal to y): the coordinate axis that keeps most of its length
        gn = 0.0
        for axis in range(-1, 6):
            if (axis >= 0) & (gn >= 1e-6):
                break
            for c in range(6):
                g[c] = y[c] if axis < 0 else (1.0 if c == axis else 0.0)
            _project_off(g, basis, rank)
            gg = 0.0
            for c in range(6):
                gg += g[c] * g[c]
            if axis < 0 or math.sqrt(gg) > gn:
                gn = math.sqrt(gg)
                for c in range(6):
                    toward_g[c] = g[c]
        for c in range(6):
            g[c] = toward_g[c]
        if gn < 1e-12:  # rank < 6 here: best is returned below
            break
        # ratio test along g; points with pts[j] . g <= eps (e.g. the other cone edges of a
        # contact whose plane is already tight, a hair above 0 by rounding) cannot stop it
        t_min = np.inf
        hi = -np.inf
        for j in range(n):
            d = 0.0
            for c in range(6):
                d += pts[j, c] * g[c]
            pg[j] = d
            hi = max(hi, d)
            if d > 1e-10 * gn:
                t_min = min(t_min, max(0.0, (1.0 - py[j]) / d))
        if t_min == np.inf:  # every point on the far side of g: not force-closed
            return min(best, hi / gn)
        for c in range(6):
            y[c] += t_min * g[c]
        for j in range(n):
            py[j] += t_min * pg[j]
    if rank < 6:
        return best
    # the simplex tableau: inv = (rows of the tight points)^-1, tab = pts inv (pts[j] in the basis)
    for i in range(6):
        for c in range(6):
            basis[i, c] = pts[tight[i], c]
            inv[i, c] = 0.0
        inv[i, i] = 1.0
    for col in range(6):  # Gauss-Jordan with partial pivoting
        piv = col
        for r in range(col + 1, 6):
            if abs(basis[r, col]) > abs(basis[piv, col]):
                piv = r
        if abs(basis[piv, col]) < 1e-13:
            return best
        f = 1.0 / basis[piv, col]
        for c in range(6):  # rows col and piv swapped (nothing moves if they are one), the pivot row scaled
            swap = basis[piv, c]
            basis[piv, c] = basis[col, c]
            basis[col, c] = swap * f
            swap = inv[piv, c]
            inv[piv, c] = inv[col, c]
            inv[col, c] = swap * f
        for r in range(6):
            f = basis[r, col]
            if (r != col) & (f != 0.0):
                for c in range(6):
                    basis[r, c] -= f * basis[col, c]
                    inv[r, c] -= f * inv[col, c]
    for j in range(n):
        for i in range(6):
            d = 0.0
            for c in range(6):
                d += pts[j, c] * inv[c, i]
            tab[j, i] = d
    yy = 0.0
    for c in range(6):
        yy += y[c] * y[c]
    # pivots: edge i of the vertex is e = -inv[:, i] (tight row i leaves); pts[j] . e = -tab[j, i]
    for _ in range(steps):
        if 1.0 < decide * math.sqrt(yy):  # offset 1 / |y| below decide (checked below from the points)
            break
        grown = yy * (1.0 + 1e-9)
        leave = -1
        enter = -1
        step = 0.0
        for i in range(6):
            ye = 0.0
            ee = 0.0
            for c in range(6):
                ye -= y[c] * inv[c, i]
                ee += inv[c, i] * inv[c, i]
            eps = 1e-10 * math.sqrt(ee)
            t_min = np.inf
            j_min = -1
            for j in range(n):
                pe = -tab[j, i]
                if pe > eps:
                    t = max(0.0, (1.0 - py[j]) / pe)
                    if t < t_min:
                        t_min = t
                        j_min = j
            if j_min < 0:  # an unbounded edge: every point on the far side of e
                for c in range(6):
                    g[c] = -inv[c, i]
                return min(best, _support(pts, g) / math.sqrt(ee))
            ny = yy + t_min * (2.0 * ye + t_min * ee)
            if ny > grown:
                grown = ny
                leave = i
                enter = j_min
                step = t_min
        if leave < 0:  # a local minimum of the offset (or a degenerate vertex: no edge grows)
            break
        # y moves along edge `leave`; row `enter` takes its place in the basis
        tight[leave] = enter
        f = 1.0 / tab[enter, leave]
        for c in range(6):  # each read before it is scaled
            y[c] -= step * inv[c, leave]
            inv[c, leave] *= f
            g[c] = tab[enter, c]
        for j in range(n):
            py[j] -= step * tab[j, leave]
            tab[j, leave] *= f
        for c in range(6):
            if (c != leave) & (g[c] != 0.0):
                for r in range(6):
                    inv[r, c] -= inv[r, leave] * g[c]
                for j in range(n):
                    tab[j, c] -= tab[j, leave] * g[c]
        yy = 0.0
        for c in range(6):
            yy += y[c] * y[c]
    return min(best, _support(pts, y) / math.sqrt(yy))


@kernel(
    "float64[::1](float64[:, :, ::1], int64[:, ::1], int64[:, ::1], int64[:, ::1], float64[::1], boolean, int64)",
    fastmath=_FAST,
)
def transferred_facet_bounds(
    wrenches: np.ndarray,
    rows: np.ndarray,
    first: np.ndarray,
    then: np.ndarray,
    decide: np.ndarray,
    move_to_front: bool = True,
    descend_after: int = -1,
) -> np.ndarray:
    """Upper bounds on Q for candidate grasps, from facets transferred to each.

    wrenches (F, k, 6) per-face primitive wrenches; rows (P, m) candidate faces in the anchor's
    slot order; first (T1, 6) then (T2, 6) the facets to walk, as flat indices slot * k + edge,
    most binding first; decide (P,) stop a candidate's walk once its bound is below this value.
    Any subset of facets gives a valid (if looser) bound; inf when no facet applies.
    `move_to_front` False walks every candidate in the given order (the old walk, for benchmarks).
    `descend_after` >= 0: a candidate still undecided after that many facets of its walk (or at
    its end, if shorter) gets a `facet_descent` from its most binding facet so far: a few pivots
    on its own hull, often to its exact Q (the walk's facets, transferred from another hull, are
    only near the candidate's own); it walks on if that leaves it undecided. -1: no descents.
    """
    n_rows, m = rows.shape
    k = wrenches.shape[1]
    n = m * k
    out = np.empty(n_rows)
    pts = np.empty((n, 6))
    a = np.empty((6, 6))
    x = np.empty(6)
    toward = np.empty(6)
    work = np.empty((n + 15, 6))
    lines = np.empty((2, n))
    n_first = first.shape[0]
    n_order = n_first + then.shape[0]
    order = np.empty(n_order, dtype=np.int64)
    for t in range(n_order):
        order[t] = t
    for p in range(n_rows):
        for s in range(m):
            f = rows[p, s]
            for e in range(k):
                for c in range(6):
                    pts[s * k + e, c] = wrenches[f, e, c]
        best = np.inf
        descended = descend_after < 0
        for pos in range(n_order + 1):
            # the one descent: after `descend_after` facets, or at the walk's end if it had no bound then
            if not descended and best < np.inf and (pos == descend_after or pos == n_order):
                descended = True
                best = min(best, facet_descent(pts, toward, decide[p], 32, work, lines))
                if best < decide[p]:
                    break
            if pos == n_order:
                break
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
            norm = math.sqrt(norm)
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
                sign = 1.0 if hi <= -lo else -1.0
                for c in range(6):
                    toward[c] = sign * x[c]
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


@kernel("float64[::1](float64[:, ::1], int64[:, ::1])", fastmath=_FAST)
def gathered_support_bound(support: np.ndarray, index: np.ndarray) -> np.ndarray:
    """min over directions d of max over slots s of support[index[p, s], d], for every row p.

    Slot by slot over all directions (contiguous rows of `support`), which vectorises: twice as
    fast as direction by direction."""
    n_rows, m = index.shape
    n_dirs = support.shape[1]
    out = np.empty(n_rows)
    hi = np.empty(n_dirs)
    for p in range(n_rows):
        first = support[index[p, 0]]
        for d in range(n_dirs):
            hi[d] = first[d]
        for s in range(1, m):
            row = support[index[p, s]]
            for d in range(n_dirs):
                hi[d] = max(hi[d], row[d])
        best = np.inf
        for d in range(n_dirs):
            best = min(best, hi[d])
        out[p] = best
    return out


@kernel("boolean[::1](float64[:, :, ::1], float64, int64)", locals={"first": "int64", "arg": "int64"})
def separated(wrench_sets: np.ndarray, tol: float, iterations: int = 64) -> np.ndarray:
    """True where a direction u with max_w u . w < -tol proves the origin outside the hull.

    Frank-Wolfe towards the hull point nearest the origin: every iterate x that has all
    wrenches strictly on its far side (w . x > tol |x|) separates the origin. Grasps whose origin
    is inside or close are left undecided (False) for the exact hull.
    """
    n_sets, n, _ = wrench_sets.shape
    out = np.empty(n_sets, dtype=np.bool_)
    x = np.empty(6)
    for b in range(n_sets):
        out[b] = False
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
            norm = math.sqrt(xx)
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


#: compositions (t_1, t_2, t_3) of a three-contact facet: how many affinely independent wrenches
#: each contact's cone polygon puts on it (1 a vertex, 2 an edge, 3 the whole polygon)
_COMPOSITIONS = np.array(
    [[2, 2, 2], [3, 2, 1], [3, 1, 2], [2, 3, 1], [2, 1, 3], [1, 3, 2], [1, 2, 3], [3, 3, 0], [3, 0, 3], [0, 3, 3]],
    dtype=np.int64,
)


#: for each of 4 columns, the other 3 (the minors of a 3 x 4 matrix)
_OTHERS = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]], dtype=np.int64)


def cone_facet_capacity(edges: int) -> int:
    """How many candidate facets `cone_facets` enumerates for three contacts with k edges."""
    return edges**3 + 6 * edges**2 + 3


@kernel(
    "void(float64[::1], float64[::1], float64[::1], int64, float64[:, :, :, ::1])",
    fastmath=_FAST,
    no_cpython_wrapper=True,
)
def _part_rows(base: np.ndarray, a: np.ndarray, b: np.ndarray, k: int, out: np.ndarray) -> None:
    """Every constraint row on x = (n, d) (row . x = 0) one contact can add to a facet, into out (4, k, 3, 7):
    [1, j] a vertex j (n . w_j = d), [2, j] an edge j, j + 1 (n . (w_j+1 - w_j) = 0, n . midpoint
    = d), [3, 0] the whole polygon (n . a = n . b = 0, n . base = d); w_j = base + cos t_j a + sin t_j b.
    Written in place (an array assignment of the result would cost a third of `cone_facets`' compile time),
    only the rows named (`cone_facets` reads no other)."""
    for j in range(k):
        t0, t1 = 2.0 * np.pi * j / k, 2.0 * np.pi * (j + 1) / k
        cos0, sin0, cos1, sin1 = math.cos(t0), math.sin(t0), math.cos(t1), math.sin(t1)
        for c in range(6):
            w0 = base[c] + cos0 * a[c] + sin0 * b[c]
            w1 = base[c] + cos1 * a[c] + sin1 * b[c]
            out[1, j, 0, c] = w0
            out[2, j, 0, c] = (cos1 - cos0) * a[c] + (sin1 - sin0) * b[c]  # w1 - w0
            out[2, j, 1, c] = 0.5 * (w0 + w1)
        out[1, j, 0, 6] = -1.0
        out[2, j, 0, 6] = 0.0
        out[2, j, 1, 6] = -1.0
    for c in range(6):
        out[3, 0, 0, c] = a[c]
        out[3, 0, 1, c] = b[c]
        out[3, 0, 2, c] = base[c]
    out[3, 0, 0, 6] = 0.0
    out[3, 0, 1, 6] = 0.0
    out[3, 0, 2, 6] = -1.0


@kernel(
    "int64(float64[:, ::1], int64, int64, float64[:, ::1], int64, float64)", fastmath=_FAST, no_cpython_wrapper=True
)
def _gram_schmidt(rows: np.ndarray, first: int, count: int, basis: np.ndarray, have: int, keep: float) -> int:
    """Modified Gram-Schmidt of rows[first:count] (7D) into basis (7, 7) after its orthonormal rows
    basis[:have], until it has 7: a row is kept (normalised into basis[have]) when more than `keep`
    of its squared length is left off them (and more than 1e-30). Returns how many rows basis has then.

    One helper for both of `cone_facets`' uses: its constraint rows (keep 1e-18: a row not kept is a
    dependent one), and completing the basis with the coordinate axes (keep 0.01; the axes'
    left-overs sum to 7 - have, so the 7 are always reached, barring NaNs)."""
    for r in range(first, count):
        if have == 7:
            break
        scale = 0.0
        for c in range(7):
            basis[have, c] = rows[r, c]
            scale += rows[r, c] * rows[r, c]
        for s in range(have):
            dot = 0.0
            for c in range(7):
                dot += basis[have, c] * basis[s, c]
            for c in range(7):
                basis[have, c] -= dot * basis[s, c]
        norm = 0.0
        for c in range(7):
            norm += basis[have, c] * basis[have, c]
        if norm > keep * scale and norm > 1e-30:
            root = math.sqrt(norm)
            for c in range(7):
                basis[have, c] /= root
            have += 1
    return have


@kernel(
    "int64(float64[:, ::1], int64, float64, float64[:, ::1], int64[:, ::1])",
    fastmath=_FAST,
    locals={"count": "int64", "s": "int64", "above": "boolean", "below": "boolean", "touch": "boolean"},
)
def cone_facets(points: np.ndarray, k: int, tol: float, eq: np.ndarray, simplices: np.ndarray) -> int:
    """The facets of the convex hull of three contacts' cone-edge wrenches, without Qhull.

    `points` (3k, 6), slot-major: contact i's wrenches w_ij = base + cos t_j a + sin t_j b
    (t_j = 2 pi j / k) lie on an ellipse in a 2D plane, so a supporting hyperplane meets each
    contact's polygon in nothing, a vertex, an edge or the whole polygon, and a facet is spanned
    by 6 wrenches taken that way (`_COMPOSITIONS`): k^3 + 6 k^2 + 3 candidates in all, each a
    null vector of 6 linear conditions, kept if every other wrench lies strictly on one side.
    Writes Qhull's convention (eq: unit normal n and -d, with n . w <= d inside; simplices: the
    6 spanning wrenches' indices) and returns the number of facets, or -1 when the input is not
    of that form (shapes, wrenches off their ellipse) or not in general position (a dependent
    condition, a facet through a wrench other than its spanning part or missing one of those by
    more than `tol`): the caller then asks Qhull. Made for coordinates of order 1, as the
    hierarchy's normalised meshes give (offsets agree with Qhull's to 1e-10 up to 1000x that;
    from 1e4x they drift by up to 1e-7, and the grasps mostly go to Qhull).
    """
    m = 3
    capacity = k * k * (k + 6) + 3
    # the checks below combine conditions with | (one block each): no short-circuit is needed
    if ((k < 3) | (points.shape[0] != m * k) | (points.shape[1] != 6) | (eq.shape[0] < capacity) | (eq.shape[1] != 7)
            | (simplices.shape[0] < capacity) | (simplices.shape[1] != 6)):  # fmt: skip
        return -1
    base = np.empty((m, 6))
    a = np.empty((m, 6))
    b = np.empty((m, 6))
    cos_t = np.empty(k)
    sin_t = np.empty(k)
    for j in range(k):
        cos_t[j] = math.cos(2.0 * np.pi * j / k)
        sin_t[j] = math.sin(2.0 * np.pi * j / k)
    for i in range(m):
        for c in range(6):
            base[i, c] = 0.0
            a[i, c] = 0.0
            b[i, c] = 0.0
        for j in range(k):
            for c in range(6):
                w = points[i * k + j, c]
                base[i, c] += w / k
                a[i, c] += 2.0 * cos_t[j] * w / k
                b[i, c] += 2.0 * sin_t[j] * w / k
        aa = 0.0
        bb = 0.0
        ab = 0.0
        for c in range(6):
            aa += a[i, c] * a[i, c]
            bb += b[i, c] * b[i, c]
            ab += a[i, c] * b[i, c]
        off = aa * bb - ab * ab <= 1e-12 * max(aa * bb, 1e-300)  # a flat polygon (mu = 0): not this form
        for j in range(k):
            for c in range(6):
                off |= abs(base[i, c] + cos_t[j] * a[i, c] + sin_t[j] * b[i, c] - points[i * k + j, c]) > tol
        if off:
            return -1
    parts = np.empty((m, 4, k, 3, 7))
    for i in range(m):
        _part_rows(base[i], a[i], b[i], k, parts[i])
    basis = np.empty((7, 7))
    axes = np.empty((7, 7))  # the coordinate axes of x, which complete a basis
    for r in range(7):
        for c in range(7):
            axes[r, c] = 0.0
        axes[r, r] = 1.0
    proj = np.empty((3, 4))
    y = np.empty(4)
    x = np.empty(7)
    chosen = np.empty(3, dtype=np.int64)  # each contact's vertex or edge on the facet (c1, c2, c3)
    count = 0
    for comp in range(_COMPOSITIONS.shape[0]):
        kinds = _COMPOSITIONS[comp]
        t1 = kinds[0]
        t2 = kinds[1]
        t3 = kinds[2]
        n1 = k if t1 % 3 else 1  # a vertex or an edge: k choices; nothing or the whole polygon: one
        n2 = k if t2 % 3 else 1
        n3 = k if t3 % 3 else 1
        free = t3 + 1  # dimension of the null space of the first two contacts' rows
        # the third contact's rows in the free basis (below), padded to 3 x 4 by the unit rows
        # e_(t3 + 1) .. e_3: the generalised cross product of the 3 rows is then the null vector y
        # of the t3 x free block (zero beyond it), for every t3 alike; the unit pattern is also
        # zero right of the block (f >= free > r + 1 for r < t3), which alone is rewritten per facet
        for r in range(3):
            for f in range(4):
                proj[r, f] = 0.0
            proj[r, r + 1] = 1.0
        top = t1 + t2  # the free basis: basis[top:top + free]
        for c1 in range(n1):
            chosen[0] = c1
            # each contact's rows (parts[i, kind, choice][:kind]) into the basis
            dependent = _gram_schmidt(parts[0, t1, c1], 0, t1, basis, 0, 1e-18) != t1  # returned below (n2 >= 1)
            for c2 in range(n2):
                chosen[1] = c2
                if (dependent | (_gram_schmidt(parts[1, t2, c2], 0, t2, basis, t1, 1e-18) != top)
                        | (_gram_schmidt(axes, 0, 7, basis, top, 0.01) != 7)):  # fmt: skip
                    return -1
                for c3 in range(n3):
                    chosen[2] = c3
                    scale = 1.0
                    third = parts[2, t3, c3]
                    for r in range(t3):
                        nr = 0.0
                        for f in range(free):
                            dot = 0.0
                            for c in range(7):
                                dot += third[r, c] * basis[top + f, c]
                            proj[r, f] = dot
                            nr += dot * dot
                        scale *= math.sqrt(nr)
                    for f in range(4):  # y_f: (-1)^f times the minor of the columns other than f
                        p = _OTHERS[f, 0]
                        q = _OTHERS[f, 1]
                        r = _OTHERS[f, 2]
                        det = (
                            proj[0, p] * (proj[1, q] * proj[2, r] - proj[1, r] * proj[2, q])
                            - proj[0, q] * (proj[1, p] * proj[2, r] - proj[1, r] * proj[2, p])
                            + proj[0, r] * (proj[1, p] * proj[2, q] - proj[1, q] * proj[2, p])
                        )
                        y[f] = -det if f % 2 else det
                    ny = 0.0
                    for f in range(free):
                        ny += y[f] * y[f]
                    for c in range(7):
                        v = 0.0
                        for f in range(free):
                            v += y[f] * basis[top + f, c]
                        x[c] = v
                    nn = 0.0
                    for c in range(6):
                        nn += x[c] * x[c]
                    # x = V y, |x| = |y|: a normal part this small is no hyperplane
                    if (ny <= 1e-18 * scale * scale) | (nn <= 1e-18 * ny):
                        return -1
                    nn = math.sqrt(nn)
                    for c in range(7):
                        x[c] /= nn
                    # every wrench off the spanning part strictly on one side
                    above = False
                    below = False
                    touch = False
                    for i in range(m):
                        kind = kinds[i]
                        on = chosen[i] if kind else -1  # the spanning vertices skipped: on (and on + 1)
                        after = (on + 1) % k if kind == 2 else -1
                        hb = 0.0
                        ha = 0.0
                        hbb = 0.0
                        for c in range(6):
                            hb += x[c] * base[i, c]
                            ha += x[c] * a[i, c]
                            hbb += x[c] * b[i, c]
                        for j in range(k if kind < 3 else 0):  # the whole polygon spans: none to check
                            v = hb + ha * cos_t[j] + hbb * sin_t[j] - x[6]
                            up = v > tol
                            down = v < -tol
                            off = (j != on) & (j != after)
                            above |= off & up
                            below |= off & down
                            touch |= off & (up == down)  # neither: on the plane (or NaN)
                        if above & below:
                            break
                    if above & below:
                        continue
                    sign = -1.0 if above else 1.0
                    for c in range(6):
                        eq[count, c] = sign * x[c]
                    eq[count, 6] = -sign * x[6]
                    # the spanning wrenches (a vertex: on; an edge: on, on + 1; the polygon: 0, k // 3,
                    # 2k // 3), each on the plane as given; `touch` (a supporting plane through a
                    # wrench beyond its spanning part) or one off it: not general
                    s = 0
                    for i in range(m):
                        kind = kinds[i]
                        for r in range(kind):
                            at = i * k + ((chosen[i] + r) % k if kind < 3 else (r * k) // 3)
                            simplices[count, s] = at
                            s += 1
                            v = 0.0
                            for c in range(6):
                                v += x[c] * points[at, c]
                            touch |= abs(v - x[6]) > tol
                    if touch:
                        return -1
                    count += 1
    return count
