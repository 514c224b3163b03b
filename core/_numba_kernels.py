"""numba kernels, bit-identical to the numpy code they replace (see :mod:`.kernels`).

Importing this module needs numba; :func:`roughcharge.core.kernels.get` imports it lazily.
Every function mirrors a numpy expression operation by operation (same order, same precision);
the comment above each names the numpy code it must match.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numpy as np

F = TypeVar("F", bound=Callable[..., Any])


def _jit(fn: F) -> F:
    # no fastmath: IEEE semantics, no reassociation, no FMA contraction
    return cast(F, numba.njit(cache=True, nogil=True)(fn))


@_jit
def _max0(x: float) -> float:
    # np.maximum(x, 0.0): the first argument when x >= 0 or NaN
    return x if (x >= 0.0 or x != x) else 0.0


@_jit
def place_surfaces(
    b: Any,
    darts: Any,
    n_take: Any,
    cap: float,
    cell: float,
    g: int,
    block: int,
    margin: Any,
    grid: Any,
    gcount: Any,
    px: Any,
    py: Any,
    placed: Any,
) -> None:
    """Dart placement of :func:`roughcharge.core.reconstruction._place_numpy`, surface by surface.

    The same darts, checks and bits as the numpy code, including the dart angles: φ = 2π u in
    float64 and ``np.cos(φ)``/``np.sin(φ)``, which numba lowers to the C library's cos/sin, the
    functions numpy's float64 loops call (checked at load, see :func:`trig_matches`). ``grid``
    (g², slots, 4) float32 and ``gcount`` (g²,) are scratch, reset per surface.
    """
    n_s = b.shape[0]
    n_max = b.shape[1]
    tries = darts.shape[1]
    slots = grid.shape[1]
    two_pi = 2.0 * np.pi
    pk = np.empty(block, dtype=np.int64)
    pc = np.empty(block, dtype=np.int64)
    pcx = np.empty(block, dtype=np.float64)
    pcy = np.empty(block, dtype=np.float64)
    pfx = np.empty(block, dtype=np.float32)
    pfy = np.empty(block, dtype=np.float32)
    pfr = np.empty(block, dtype=np.float32)
    keep = np.empty(block, dtype=np.bool_)
    for s in range(n_s):
        gcount[:] = 0
        n_blocks = (n_take[s] + block - 1) // block
        for blk in range(n_blocks):
            k0 = blk * block
            k1 = min(k0 + block, n_max)
            for t in range(tries):
                # 1. darts against the placed set (state at the start of this try)
                npass = 0
                pending = False
                for k in range(k0, k1):
                    rad = b[s, k]
                    if not (rad > 0) or placed[s, k]:
                        continue
                    pending = True
                    rho = (cap - rad) * np.sqrt(np.float64(darts[s, t, k, 0]))
                    phi = two_pi * np.float64(darts[s, t, k, 1])
                    cx = rho * np.cos(phi)
                    cy = rho * np.sin(phi)
                    ix = np.int64((cx + cap) / cell) + 1
                    iy = np.int64((cy + cap) / cell) + 1
                    c = iy * g + ix
                    if gcount[c] >= slots:
                        continue
                    fcx = np.float32(cx)
                    fcy = np.float32(cy)
                    frad = np.float32(rad)
                    free = True
                    for dy in range(-1, 2):
                        for dx in range(-1, 2):
                            cc = c + dy * g + dx
                            for sl in range(gcount[cc]):
                                ddx = grid[cc, sl, 0] - fcx
                                ddy = grid[cc, sl, 1] - fcy
                                reach = grid[cc, sl, 2] + frad
                                if ddx * ddx + ddy * ddy < reach * reach * margin:
                                    free = False
                                    break
                            if not free:
                                break
                        if not free:
                            break
                    if free:
                        pk[npass] = k
                        pc[npass] = c
                        pcx[npass] = cx
                        pcy[npass] = cy
                        pfx[npass] = fcx
                        pfy[npass] = fcy
                        pfr[npass] = frad
                        npass += 1
                if not pending:
                    break
                # 2. a passing dart loses to an earlier-ranked passing dart it overlaps
                for i in range(npass):
                    keep[i] = True
                    for j in range(i):
                        dxx = pfx[i] - pfx[j]
                        dyy = pfy[i] - pfy[j]
                        rr = pfr[i] + pfr[j]
                        if dxx * dxx + dyy * dyy < rr * rr * margin:
                            keep[i] = False
                            break
                # 3. accept in rank order while the cell has a free slot
                for i in range(npass):
                    if not keep[i]:
                        continue
                    c = pc[i]
                    sl = gcount[c]
                    if sl >= slots:
                        continue
                    grid[c, sl, 0] = pfx[i]
                    grid[c, sl, 1] = pfy[i]
                    grid[c, sl, 2] = pfr[i]
                    gcount[c] = sl + 1
                    k = pk[i]
                    px[s, k] = pcx[i]
                    py[s, k] = pcy[i]
                    placed[s, k] = True


@_jit
def cos_sin(phi: Any, cos_out: Any, sin_out: Any) -> None:
    """``np.cos(phi)``, ``np.sin(phi)`` element by element, as :func:`place_surfaces` has them."""
    for i in range(phi.size):
        cos_out[i] = np.cos(phi[i])
        sin_out[i] = np.sin(phi[i])


@_jit
def stable_ties(keys: Any, perm: Any) -> None:
    """Turn ``perm`` = an (unstable) ``np.argsort(keys, axis=1)`` into the stable one, in place.

    A sort orders distinct keys uniquely; only runs of equal keys can differ, and a stable sort
    orders each run by index: sorting the indices of every run gives
    ``np.argsort(keys, axis=1, kind="stable")`` exactly.
    """
    n = keys.shape[1]
    for s in range(keys.shape[0]):
        i = 0
        while i < n:
            v = keys[s, perm[s, i]]
            j = i + 1
            while j < n and keys[s, perm[s, j]] == v:
                j += 1
            if j - i > 1:
                perm[s, i:j] = np.sort(perm[s, i:j])
            i = j


@_jit
def order_by_distance(
    by_dist: Any,
    dist: Any,
    px: Any,
    py: Any,
    b: Any,
    a: Any,
    placed: Any,
    seeded: Any,
    x_out: Any,
    y_out: Any,
    b_out: Any,
    a_out: Any,
    valid_out: Any,
    order_out: Any,
    rho_out: Any,
) -> None:
    """Rows of each surface in the order ``by_dist`` (S, n_max), written transposed (n_max, S).

    Mirrors ``np.take_along_axis(v, by_dist, axis=1)`` and ``np.ascontiguousarray(v.T)`` of
    :func:`roughcharge.core.reconstruction.reconstruct`; ``rho_out`` is
    ``np.where(placed, dist, 0.0)`` in that order.
    """
    for s in range(dist.shape[0]):
        for j in range(by_dist.shape[1]):
            k = by_dist[s, j]
            x_out[j, s] = px[s, k]
            y_out[j, s] = py[s, k]
            b_out[j, s] = b[s, k]
            a_out[j, s] = a[s, k]
            valid_out[j, s] = placed[s, k]
            order_out[j, s] = seeded[s, k]
            rho_out[j, s] = dist[s, k] if placed[s, k] else 0.0


@_jit
def load_sums(
    low: Any,
    sq: Any,
    core: Any,
    plane: Any,
    columns: Any,
    n_rows: int,
    e_star: float,
    flat: bool,
    w_out: Any,
    f_out: Any,
) -> None:
    """:func:`roughcharge.core.contact.load_sums` of ``columns`` into ``w_out``, ``f_out``."""
    m = columns.shape[0]
    acc_f = np.zeros(m)
    acc_w = np.zeros(m)
    for i in range(n_rows):
        for j in range(m):
            d = _max0(plane[j] - low[i, columns[j]])
            cd = sq[i, columns[j]] * (d * np.sqrt(d))
            if i == 0:
                acc_f[j] = cd
                acc_w[j] = cd * d
            else:
                acc_f[j] += cd
                acc_w[j] += cd * d
    kf = 4.0 / 3.0 * e_star
    kw = 8.0 / 15.0 * e_star
    for j in range(m):
        f = kf * acc_f[j]
        w = kw * acc_w[j]
        if not flat:
            dp = _max0(plane[j])
            cc = e_star * np.sqrt(core[columns[j]]) * dp * np.sqrt(dp)
            f = f + (4.0 / 3.0) * cc
            w = w + (8.0 / 15.0) * cc * dp
        f_out[j] = f
        w_out[j] = w


@_jit
def energy_sum(
    low: Any, sq: Any, core: Any, plane: Any, n_rows: int, e_star: float, flat: bool, w_out: Any
) -> None:
    """:func:`roughcharge.core.contact.elastic_energy_J` into ``w_out``."""
    m = plane.shape[0]
    acc = np.zeros(m)
    for i in range(n_rows):
        for j in range(m):
            d = _max0(plane[j] - low[i, j])
            x = sq[i, j] * (d * d * np.sqrt(d))
            if i == 0:
                acc[j] = x
            else:
                acc[j] += x
    kw = 8.0 / 15.0 * e_star
    for j in range(m):
        w = kw * acc[j]
        if not flat:
            dp = _max0(plane[j])
            w = w + (8.0 / 15.0) * e_star * np.sqrt(core[j]) * dp * dp * np.sqrt(dp)
        w_out[j] = w


@_jit
def rows_below(low: Any, plane: Any) -> int:
    """:func:`roughcharge.core.impact._rows_below`, the same doubling of the row window,
    scanned row by row (contiguous)."""
    n, m = low.shape
    counts = np.zeros(m, dtype=np.int64)
    done = 0
    k = 16
    while True:
        kk = min(k, n)
        for i in range(done, kk):
            for j in range(m):
                if low[i, j] < plane[j]:
                    counts[j] += 1
        done = kk
        if kk >= n:
            break
        more = False
        for j in range(m):
            if low[k - 1, j] < plane[j]:
                more = True
                break
        if not more:
            break
        k *= 2
    best = 0
    for j in range(m):
        if counts[j] > best:
            best = counts[j]
    return best


@_jit
def contact_terms(
    low: Any,
    tip: Any,
    b: Any,
    a: Any,
    plane: Any,
    n_rows: int,
    e_star: float,
    hemisphere: bool,
    d_out: Any,
    force_out: Any,
    area_out: Any,
    pressure_out: Any,
) -> int:
    """Per-asperity δ, force, macro area of :func:`roughcharge.core.contact.contact_state`
    (rows ``n_rows``, all columns) for each row of planes ``plane`` (G, m), into (G, n, m)
    arrays, and the mean pressures of the touching ones, packed in (g, row, column) order into
    ``pressure_out``. Returns their number."""
    n_g = plane.shape[0]
    m = plane.shape[1]
    n_touch = 0
    kf = (4.0 / 3.0) * e_star
    for g in range(n_g):
        for i in range(n_rows):
            for j in range(m):
                d = _max0(plane[g, j] - low[i, j])
                force = kf * np.sqrt(tip[i, j]) * d * np.sqrt(d)
                if hemisphere:
                    area = np.pi * tip[i, j] * d
                else:
                    aa = a[i, j]
                    x = d / (aa if aa > 0 else 1.0)
                    x = x if x <= 1.0 or x != x else 1.0
                    y = 1.0 - x
                    area = np.pi * b[i, j] * b[i, j] * (1.0 - y * y)
                d_out[g, i, j] = d
                force_out[g, i, j] = force
                area_out[g, i, j] = area
                if d > 0:
                    pressure_out[n_touch] = force / (area if area > 0 else 1.0)
                    n_touch += 1
    return n_touch


@_jit
def contact_sums(
    d: Any,
    force: Any,
    area: Any,
    ratio: Any,
    a: Any,
    rho: Any,
    tip: Any,
    hertz_limit: float,
    n_rows: int,
    sums: Any,
    rho_out: Any,
) -> None:
    """Sums over asperities of :func:`roughcharge.core.contact.contact_state` into ``sums``
    (G, 7, m): force, energy, macro area, real area, contacts, flattened, force beyond the
    Hertz range (δ > ``hertz_limit`` r_tip or δ > a); and ``rho_out`` (G, m), for each row g of
    the (G, n, m) terms of :func:`contact_terms`. ``ratio`` holds A_r/A_c of the touching
    asperities, packed as by :func:`contact_terms`."""
    n_g = d.shape[0]
    m = d.shape[2]
    q_touch = 0
    for g in range(n_g):
        for j in range(m):
            rho_out[g, j] = 0.0
            for q in range(7):
                sums[g, q, j] = 0.0
        for i in range(n_rows):
            for j in range(m):
                dd = d[g, i, j]
                touching = dd > 0
                f = force[g, i, j]
                ar = area[g, i, j]
                r = 0.0
                if touching:
                    r = ratio[q_touch]
                    q_touch += 1
                e = 0.4 * f * dd
                fl = 1.0 if (touching and dd > a[i, j]) else 0.0
                tc = 1.0 if touching else 0.0
                bf = f if (touching and (dd > hertz_limit * tip[i, j] or dd > a[i, j])) else 0.0
                if i == 0:
                    sums[g, 0, j] = f
                    sums[g, 1, j] = e
                    sums[g, 2, j] = ar
                    sums[g, 3, j] = r * ar
                    sums[g, 4, j] = tc
                    sums[g, 5, j] = fl
                    sums[g, 6, j] = bf
                else:
                    sums[g, 0, j] += f
                    sums[g, 1, j] += e
                    sums[g, 2, j] += ar
                    sums[g, 3, j] += r * ar
                    sums[g, 4, j] += tc
                    sums[g, 5, j] += fl
                    sums[g, 6, j] += bf
                edge = (rho[i, j] + np.sqrt(ar / np.pi)) if touching else 0.0
                if edge > rho_out[g, j]:
                    rho_out[g, j] = edge


@_jit
def count_within(rho: Any, valid: Any, reach: float) -> int:
    """Max over columns of #(valid and ρ ≤ reach), as in ``wrap_on_core``."""
    best = 0
    n, m = rho.shape
    for j in range(m):
        c = 0
        for i in range(n):
            if valid[i, j] and rho[i, j] <= reach:
                c += 1
        if c > best:
            best = c
    return best


@_jit
def lowest_points(theta: Any, ct: Any, st: Any, a: Any, b: Any, valid: Any, core: Any) -> Any:
    """l_i = r_core (1 - cos θ) - √(a² cos²θ + b² sin²θ), +inf where invalid or θ ≥ 1.2."""
    n, m = theta.shape
    low = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            c = ct[i, j]
            s = st[i, j]
            aa = a[i, j]
            bb = b[i, j]
            support = np.sqrt(aa * aa * c * c + bb * bb * s * s)
            if valid[i, j] and theta[i, j] < 1.2:
                low[i, j] = core[j] * (1.0 - c) - support
            else:
                low[i, j] = np.inf
    return low


@_jit
def gather_geometry(
    low: Any, order: Any, b: Any, a: Any, rho: Any, hemisphere: bool
) -> tuple[Any, Any, Any, Any, Any, Any]:
    """Rows of :func:`~roughcharge.core.contact.wrap_on_core` sorted by ``order`` (argsort of l)."""
    n, m = low.shape
    keep = 0
    for j in range(m):
        c = 0
        for i in range(n):
            if np.isfinite(low[i, j]):
                c += 1
        if c > keep:
            keep = c
    lowest = np.empty((keep, m))
    tip_out = np.empty((keep, m))
    sqrt_tip = np.empty((keep, m))
    base = np.empty((keep, m))
    height = np.empty((keep, m))
    rho_out = np.empty((keep, m))
    for i in range(keep):
        for j in range(m):
            k = order[i, j]
            lo = low[k, j]
            lowest[i, j] = lo
            if np.isfinite(lo):
                bs = b[k, j]
                as_ = a[k, j]
                tip = bs if hemisphere else bs * bs / (as_ if as_ > 0 else 1.0)
                tip_out[i, j] = tip
                sqrt_tip[i, j] = np.sqrt(tip)
                base[i, j] = bs
                height[i, j] = as_
                rho_out[i, j] = rho[k, j]
            else:
                tip_out[i, j] = 0.0
                sqrt_tip[i, j] = 0.0
                base[i, j] = 0.0
                height[i, j] = 0.0
                rho_out[i, j] = 0.0
    return lowest, tip_out, sqrt_tip, base, height, rho_out


@_jit
def newton_update(
    low: Any,
    sq: Any,
    core: Any,
    p: Any,
    todo: Any,
    n_todo: int,
    w: Any,
    f: Any,
    pw: Any,
    first: Any,
    rtol: float,
    n_rows: int,
    e_star: float,
    flat: bool,
) -> int:
    """One Newton step of :func:`roughcharge.core.impact.solve_max_plane` for the columns
    ``todo[:n_todo]`` (``w``, ``f`` their W, F; ``pw`` = (E/W)^0.4 from numpy): updates ``p``,
    drops converged columns from ``todo`` (order kept) and puts W, F of the rest in ``w``,
    ``f``. Returns the number of columns left."""
    kept = 0
    for j in range(n_todo):
        c = todo[j]
        pt = p[c]
        step = 2.5 * w[j] * (1.0 - pw[j]) / f[j]
        scale = pt - first[c]
        scale = scale if (scale >= 1e-300 or scale != scale) else 1e-300
        p[c] = pt - step
        if not (np.abs(step) <= rtol * scale):
            todo[kept] = c
            kept += 1
    if kept:
        load_sums(low, sq, core, p[todo[:kept]], todo[:kept], n_rows, e_star, flat, w, f)
    return kept


@_jit
def contact_time(
    low: Any,
    sq: Any,
    core: Any,
    plane_max: Any,
    first: Any,
    n_rows: int,
    mass: float,
    u2: Any,
    e_star: float,
    flat: bool,
    nodes: Any,
    weights: Any,
    out: Any,
) -> None:
    """:func:`roughcharge.core.impact.contact_time_s` (Gauss-Legendre in s) into ``out``, for
    each row g of ``plane_max`` (G, m) with the squared speed ``u2[g]``."""
    n_g = plane_max.shape[0]
    m = plane_max.shape[1]
    span = np.empty(m)
    total = np.empty(m)
    p = np.empty(m)
    w = np.empty(m)
    for g in range(n_g):
        for j in range(m):
            span[j] = plane_max[g, j] - first[j]
            total[j] = 0.0
        for q in range(nodes.shape[0]):
            s = nodes[q]
            wgt = weights[q]
            for j in range(m):
                p[j] = plane_max[g, j] - span[j] * s * s
            energy_sum(low, sq, core, p, n_rows, e_star, flat, w)
            for j in range(m):
                x = u2[g] - 2.0 * w[j] / mass
                x = x if (x >= 1e-300 or x != x) else 1e-300
                total[j] += wgt * s / np.sqrt(x)
        for j in range(m):
            out[g, j] = 4.0 * span[j] * total[j]


@_jit
def pair_candidates_column(
    xa: Any,
    ya: Any,
    rho_a: Any,
    ea: Any,
    la: Any,
    ba: Any,
    va: Any,
    xb: Any,
    yb: Any,
    rho_b: Any,
    eb: Any,
    lb: Any,
    bb: Any,
    vb: Any,
    slack: float,
    out_i: Any,
    out_j: Any,
) -> int:
    """Asperity pairs (i, j) of one column that can overlap (``pair_contact.pair_candidates``).

    The same lower bound of the wall-plane distance as the numpy loop, with the slack applied
    to the reach only (the result is a superset: every pair :func:`pair_contacts` tests
    exactly is listed, so the contacts do not depend on which path made the list). Writes the
    pairs in (i, j) order into ``out_i``/``out_j`` and returns their number.

    Only a window of j is tested: as max(e_a, e_b) ≤ e_a + e_b, the radial test below
    rejects every pair with ρ_b - e_b > ρ_a + e_a + R or ρ_b + e_b < ρ_a - e_a - R, R the
    largest reach plus 0.1 %; the window's ends come from a running maximum of ρ_b + e_b and a
    running minimum of ρ_b - e_b over the valid rows (monotone whatever the rows' order), so
    the list is the same as testing every j.
    """
    nb = xb.shape[0]
    pm = np.empty(nb)
    sm = np.empty(nb)
    run = -np.inf
    b_max_b = 0.0
    for j in range(nb):
        if vb[j]:
            run = max(run, rho_b[j] + eb[j])
            b_max_b = max(b_max_b, bb[j])
        pm[j] = run
    run = np.inf
    for j in range(nb - 1, -1, -1):
        if vb[j]:
            run = min(run, rho_b[j] - eb[j])
        sm[j] = run
    b_max_a = 0.0
    for i in range(xa.shape[0]):
        if va[i]:
            b_max_a = max(b_max_a, ba[i])
    width = ((b_max_a + b_max_b) * (1.0 + slack) + 1e-12) * 1.001 + 1e-12
    n = 0
    for i in range(xa.shape[0]):
        if not va[i]:
            continue
        j0 = np.searchsorted(pm, rho_a[i] - ea[i] - width, side="left")
        j1 = np.searchsorted(sm, rho_a[i] + ea[i] + width, side="right")
        for j in range(j0, j1):
            if not vb[j]:
                continue
            reach = (ba[i] + bb[j]) * (1.0 + slack) + 1e-12
            r2 = reach * reach
            radial = abs(rho_a[i] - rho_b[j]) - max(ea[i], eb[j])
            if radial > 0.0 and radial * radial * (1.0 - 1e-6) >= r2:
                continue
            prod = rho_a[i] * rho_b[j]
            if prod > 0.0:
                omc = 1.0 - (xa[i] * xb[j] + ya[i] * yb[j]) / prod
                ang = 2.0 * la[i] * lb[j] * omc
                rad2 = radial * radial if radial > 0.0 else 0.0
                if (rad2 + ang) * (1.0 - 1e-6) >= r2:
                    continue
            out_i[n] = i
            out_j[n] = j
            n += 1
    return n


@_jit
def _pos0(x: float) -> float:
    # np.maximum(x, 0.0) as numpy 2 evaluates it: 0.0 for x <= 0 (also -0.0), NaN kept
    return x if (x > 0.0 or x != x) else 0.0


@_jit
def hypot_array(x: Any, y: Any, out: Any) -> None:
    """math.hypot (the C library's) elementwise, to compare with np.hypot (kernels.py)."""
    for i in range(x.shape[0]):
        out[i] = math.hypot(x[i], y[i])


@_jit
def _spheroid_peak_one(d: float, a1: float, b1: float, a2: float, b2: float) -> Any:
    # pair_contact._spheroid_peak for one pair: the same golden-section steps
    lo = d - b2
    lo = lo if (lo > 0.0 or lo != lo) else 0.0
    hi = b1 if b1 <= d else d
    g = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(60):
        m1 = hi - g * (hi - lo)
        m2 = lo + g * (hi - lo)
        q1 = m1 / b1
        r1 = (d - m1) / b2
        h1 = a1 * np.sqrt(_pos0(1.0 - q1 * q1)) + a2 * np.sqrt(_pos0(1.0 - r1 * r1))
        q2 = m2 / b1
        r2 = (d - m2) / b2
        h2 = a1 * np.sqrt(_pos0(1.0 - q2 * q2)) + a2 * np.sqrt(_pos0(1.0 - r2 * r2))
        if h1 >= h2:
            hi = m2
        else:
            lo = m1
    u = 0.5 * (lo + hi)
    q = u / b1
    r = (d - u) / b2
    return a1 * np.sqrt(_pos0(1.0 - q * q)) + a2 * np.sqrt(_pos0(1.0 - r * r)), u


#: Fields of the contacts the cell kernel writes, in the order of its output's first axis.
PAIR_FIELDS = (
    "lowest_m", "tip_radius_m", "height_m", "base_radius_m", "x_m", "y_m", "arc_rho_m",
    "law_radius_m", "law_aspect", "law_radius2_m", "law_aspect2",
)  # fmt: skip


@_jit
def pair_cell_contacts(
    xa: Any, ya: Any, za: Any, sa: Any, oka: Any, ba: Any, aa: Any, pra: Any, arca: Any,
    txa: Any, tya: Any,
    xb: Any, yb: Any, zb: Any, sb: Any, okb: Any, bb: Any, ab: Any, prb: Any, arcb: Any,
    txb: Any, tyb: Any,
    n_a: int, n_b: int, core_a: Any, core_b: Any, ci: Any, cj: Any, ptr: Any, limit: float,
    hemi: bool,
) -> Any:  # fmt: skip
    """The contacts of one cell (``pair_contact.pair_contacts`` with candidates), sorted.

    Per column k: the asperity pairs among the candidates ``ci, cj`` of the column
    (``ptr[k]:ptr[k+1]``, in (i, j) order: i never decreases) whose footprints overlap,
    then the asperity–core contacts of a and of b not covered by the other body's
    footprints; the entries with a
    finite lowest point below ``limit`` are stable-sorted by it in the numpy code's row order
    (a's rows, b's rows, the pairs). The same operations as the numpy code, element by
    element. The per-asperity inputs are transposed, (S, rows) (a column's asperities
    contiguous); the cell uses the first ``n_a``/``n_b`` rows. Returns (11, n_keep, S) in the
    order of :data:`PAIR_FIELDS`, padding ``inf`` (lowest point) and 0.
    """
    n_s = core_a.shape[0]
    cap = 16
    store = np.empty((11, n_s, cap))
    count = np.zeros(n_s, dtype=np.int64)
    n_keep = 0
    cov_a = np.zeros(n_a, dtype=np.bool_)
    cov_b = np.zeros(n_b, dtype=np.bool_)
    n_pair_max = 0
    for k in range(n_s):
        c = ptr[k + 1] - ptr[k]
        if c > n_pair_max:
            n_pair_max = c
    work = np.empty((n_a + n_b + n_pair_max, 11))
    pairs = np.empty((n_pair_max, 11))
    key = np.empty(n_a + n_b + n_pair_max)
    for k in range(n_s):
        cov_a[:] = False
        cov_b[:] = False
        m_p = 0
        if n_a and n_b:
            for c in range(ptr[k], ptr[k + 1]):
                i = ci[c]
                j = cj[c]
                if i >= n_a:
                    break  # a column's candidates come in (i, j) order
                if j >= n_b:
                    continue
                if not (oka[k, i] and okb[k, j]):
                    continue
                d = math.hypot(xa[k, i] - xb[k, j], ya[k, i] - yb[k, j])
                b1 = ba[k, i]
                b2 = bb[k, j]
                if d < b2:
                    cov_a[i] = True
                if d < b1:
                    cov_b[j] = True
                if not d < b1 + b2:
                    continue
                a1 = aa[k, i]
                a2 = ab[k, j]
                if hemi:
                    sb12 = b1 + b2
                    top = np.sqrt(_pos0(sb12 * sb12 - d * d))
                    u = d * b1 / sb12
                    cos_a = top / sb12
                    t1 = b1
                    t2 = b2
                else:
                    top, u = _spheroid_peak_one(d, a1, b1, a2, b2)
                    cos_a = top / (a1 + a2)
                    t1 = b1 * b1 / (a1 if a1 > 0.0 else 1.0)
                    t2 = b2 * b2 / (a2 if a2 > 0.0 else 1.0)
                low = za[k, i] + zb[k, j] - top
                if not (low < limit and math.isfinite(low)):
                    continue
                fac = cos_a * cos_a
                tip = fac * t1 * t2 / (t1 + t2)
                frac = u / d if d > 0.0 else 0.0
                pairs[m_p, 0] = low
                pairs[m_p, 1] = tip
                pairs[m_p, 2] = top
                pairs[m_p, 3] = np.sqrt(tip * top)
                pairs[m_p, 4] = xa[k, i] + (xb[k, j] - xa[k, i]) * frac
                pairs[m_p, 5] = ya[k, i] + (yb[k, j] - ya[k, i]) * frac
                tax = txa[k, i]
                tay = tya[k, i]
                pairs[m_p, 6] = math.hypot(
                    tax + (txb[k, j] - tax) * frac, tay + (tyb[k, j] - tay) * frac
                )
                pairs[m_p, 7] = b1 * fac
                pairs[m_p, 8] = a1 / b1
                pairs[m_p, 9] = b2 * fac
                pairs[m_p, 10] = a2 / b2
                m_p += 1
        m = 0
        for body in range(2):
            if body == 0:
                n_r, x_, y_, z_, s_, ok_, b_, a_, pr_, arc_, cov_ = (
                    n_a,
                    xa,
                    ya,
                    za,
                    sa,
                    oka,
                    ba,
                    aa,
                    pra,
                    arca,
                    cov_a,
                )
                oth = core_b[k]
            else:
                n_r, x_, y_, z_, s_, ok_, b_, a_, pr_, arc_, cov_ = (
                    n_b,
                    xb,
                    yb,
                    zb,
                    sb,
                    okb,
                    bb,
                    ab,
                    prb,
                    arcb,
                    cov_b,
                )
                oth = core_a[k]
            for i in range(n_r):
                if not ok_[k, i] or cov_[i]:
                    continue
                # _core_height(hypot(X, Y), other)
                if math.isinf(oth):
                    g = 0.0
                else:
                    x1 = pr_[k, i]
                    x2 = x1 * x1
                    root = np.sqrt(_pos0(oth * oth - x2))
                    g = x2 / (oth + root)
                low = z_[k, i] - s_[k, i] + g
                if not (low < limit and math.isfinite(low)):
                    continue
                b = b_[k, i]
                a = a_[k, i]
                t = b if hemi else b * b / (a if a > 0.0 else 1.0)
                work[m, 0] = low
                work[m, 1] = t / (1.0 + t / oth)
                work[m, 2] = a
                work[m, 3] = b
                work[m, 4] = x_[k, i]
                work[m, 5] = y_[k, i]
                work[m, 6] = arc_[k, i]
                work[m, 7] = b
                work[m, 8] = a / (b if b > 0.0 else 1.0)
                work[m, 9] = oth
                work[m, 10] = 1.0
                m += 1
        for p in range(m_p):
            for q in range(11):
                work[m, q] = pairs[p, q]
            m += 1
        if m > cap:
            new_cap = cap
            while new_cap < m:
                new_cap *= 2
            grown = np.empty((11, n_s, new_cap))
            for q in range(11):
                for kk in range(k):
                    for p in range(count[kk]):
                        grown[q, kk, p] = store[q, kk, p]
            store = grown
            cap = new_cap
        for p in range(m):
            key[p] = work[p, 0]
        order = np.argsort(key[:m], kind="mergesort")
        for p in range(m):
            src = order[p]
            for q in range(11):
                store[q, k, p] = work[src, q]
        count[k] = m
        if m > n_keep:
            n_keep = m
    # (11, S, rows) -> (11, rows, S) by tiles (a plain loop writes with a stride of S),
    # padding inf (lowest point) and 0 beyond each column's count
    out = np.empty((11, n_keep, n_s))
    tile = 32
    for q in range(11):
        pad = np.inf if q == 0 else 0.0
        for p0 in range(0, n_keep, tile):
            p1 = min(p0 + tile, n_keep)
            for k0 in range(0, n_s, tile):
                k1 = min(k0 + tile, n_s)
                for p in range(p0, p1):
                    for k in range(k0, k1):
                        out[q, p, k] = store[q, k, p] if p < count[k] else pad
    return out
