"""Normal impact of a rough particle on a flat wall (paper §2.3, docs/model.md §5).

The impact is elastic, so the maximum plane position p_max follows from the energy balance
½ m u² = W(p_max) with W the elastic energy of the core and all asperities. W is a sum of
shifted Hertz terms c_i (p - l_i)_+^(5/2); g(p) = W(p)^(2/5) is the ℓ_(5/2) norm of the
convex functions c_i^(2/5) (p - l_i)_+, hence convex and increasing, and Newton's method on
g from an upper bound converges monotonically (exactly in one step for a single Hertz term).
The leapfrog (velocity-Verlet) integration of m p'' = -F(p) used by the paper is kept as the
reference (:func:`leapfrog_impact`).

Quantities reported per impact: maximum compression (approach of the particle after first
touch, p_max - p_first), maximum force F(p_max), real and apparent contact area at p_max, and
the contact time t_c = 2 ∫ dp / v(p) with v² = u² - 2 W(p)/m.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from . import kernels
from .contact import (
    ContactGeometry,
    MicroModel,
    contact_state,
    contact_states,
    elastic_energy_J,
    load_sums,
)

FloatArray = NDArray[np.float64]

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(4)
_S_NODES = 0.5 * (_GL_NODES + 1.0)
_S_WEIGHTS = 0.5 * _GL_WEIGHTS


def _rows_below(geom: ContactGeometry, plane_m: FloatArray) -> int:
    """Number of leading rows (sorted by l) with l < plane position in at least one column."""
    low = geom.lowest_m
    if low.shape[0] == 0:
        return 0
    kernel = kernels.get("rows_below")
    if kernel is not None:
        return int(kernel(low, np.ascontiguousarray(plane_m, dtype=np.float64)))
    n = low.shape[0]
    k = 16
    while k < n and np.any(low[k - 1] < plane_m):
        k *= 2
    k = min(k, n)
    return int(np.max(np.sum(low[:k] < plane_m[None, :], axis=0)))


def single_term_coefficients(
    geom: ContactGeometry, e_star_Pa: float
) -> tuple[FloatArray, FloatArray]:
    """c_j = 8/15 E* √R_j of the first (up to 64) rows, and their maximum per surface.

    One asperity alone stores W = c_j (p - l_j)^(5/2) (Hertz, docs/model.md §5), which bounds
    the root of :func:`solve_max_plane` from above.

    Returns
    -------
    c : ndarray (head, n_surfaces)
        (N/m^(3/2)).
    c_max : ndarray (n_surfaces,)
    """
    head = min(geom.lowest_m.shape[0], 64)
    c = 8.0 / 15.0 * e_star_Pa * np.sqrt(np.maximum(geom.tip_radius_m[:head], 1e-300))
    return c, np.max(c, axis=0)


def solve_max_plane(
    geom: ContactGeometry,
    kinetic_energy_J: float,
    e_star_Pa: float,
    *,
    rtol: float = 1e-12,
    max_iter: int = 60,
    upper_m: FloatArray | None = None,
    single_terms: tuple[FloatArray, FloatArray] | None = None,
) -> FloatArray:
    """Plane position p_max (m) where the stored elastic energy equals the kinetic energy.

    Solves W(p) = ½ m u² per surface by Newton on W^(2/5) from the upper bound
    min_j [l_j + (E/c_j)^(2/5)] (every single term alone would stop the particle there).
    Each surface stops iterating on its own convergence, so results do not depend on which
    surfaces share a batch.

    Parameters
    ----------
    geom : ContactGeometry
    kinetic_energy_J : float
        ½ m u² (J).
    e_star_Pa : float
        Effective modulus (Pa).
    upper_m : ndarray, optional
        A known upper bound of the root per surface (e.g. from a lower velocity, see
        :func:`impact_state`); the tighter of it and the single-term bound is used.
    single_terms : tuple of ndarray, optional
        ``single_term_coefficients(geom, e_star_Pa)``, which do not depend on the energy (for
        many energies on one geometry).

    Returns
    -------
    ndarray (n_surfaces,)
    """
    n_s = geom.core_radius_m.shape[0]
    head = min(geom.lowest_m.shape[0], 64)
    k = 8.0 / 15.0 * e_star_Pa
    p = np.full(n_s, np.inf)
    if head:
        c, c_max = single_terms or single_term_coefficients(geom, e_star_Pa)
        cols = np.arange(n_s)
        if upper_m is not None:
            # the single-term bound is ≥ l_0 + (E / max c)^0.4 (rows sorted by l): where the
            # given upper bound is already below that, it cannot tighten p (exact skip; 1e-9
            # margin for the rounding of the power)
            lb = geom.lowest_m[0] + (kinetic_energy_J / c_max) ** 0.4
            cols = np.nonzero(~(upper_m <= lb - 1e-9 * np.abs(lb)))[0]
        if cols.size == n_s:
            p = np.min(geom.lowest_m[:head] + (kinetic_energy_J / c) ** 0.4, axis=0)
        elif cols.size:
            p[cols] = np.min(
                geom.lowest_m[:head, cols] + (kinetic_energy_J / c[:, cols]) ** 0.4, axis=0
            )
    if not geom.flat:
        p = np.minimum(p, (kinetic_energy_J / (k * np.sqrt(geom.core_radius_m))) ** 0.4)
    if upper_m is not None:
        p = np.minimum(p, upper_m)
    first = geom.first_contact_m()
    todo = np.arange(n_s)
    # p only decreases (monotone Newton from above): the rows touching at the start bound all
    n_rows = _rows_below(geom, p)
    update = kernels.get("newton_update")
    if update is not None and max_iter > 0 and n_s:
        # the same steps by the compiled kernel: only (E/W)^0.4 is evaluated here (numpy)
        p = np.ascontiguousarray(p, dtype=np.float64)
        n_todo = n_s
        w, f = load_sums(geom, p, e_star_Pa, n_rows=n_rows, columns=todo)
        for _ in range(max_iter):
            if n_todo == 0:
                break
            pw = (kinetic_energy_J / w[:n_todo]) ** 0.4
            n_todo = update(
                geom.lowest_m, geom.sqrt_tip_m, geom.core_radius_m, p, todo, n_todo, w, f, pw,
                first, float(rtol), min(n_rows, geom.lowest_m.shape[0]), float(e_star_Pa),
                geom.flat,
            )  # fmt: skip
        return p
    for _ in range(max_iter):
        if todo.size == 0:
            break
        pt = p[todo]
        w, f = load_sums(geom, pt, e_star_Pa, n_rows=n_rows, columns=todo)
        step = 2.5 * w * (1.0 - (kinetic_energy_J / w) ** 0.4) / f
        p_new = pt - step
        scale = np.maximum(pt - first[todo], 1e-300)
        done = np.abs(step) <= rtol * scale
        p[todo] = p_new
        todo = todo[~done]
    return np.asarray(p, dtype=float)


def contact_time_s(
    geom: ContactGeometry,
    plane_max_m: FloatArray,
    mass_kg: float,
    velocity_m_s: float,
    e_star_Pa: float,
) -> FloatArray:
    """Contact time t_c = 2 ∫_{p_first}^{p_max} dp / √(u² - 2W(p)/m) (s), per surface.

    Substituting p = p_max - (p_max - p_first) s² removes the inverse-square-root singularity
    at the turning point; 4-point Gauss-Legendre in s (within 6e-4 of a fine leapfrog run).
    """
    first = geom.first_contact_m()
    if kernels.get("contact_time") is not None:
        planes = np.ascontiguousarray(plane_max_m, dtype=np.float64)[None, :]
        n_rows = _rows_below(geom, plane_max_m)
        times = _contact_times(geom, planes, mass_kg, [velocity_m_s], e_star_Pa, n_rows)
        return np.asarray(times[0], dtype=np.float64)
    span = plane_max_m - first
    n_rows = _rows_below(geom, plane_max_m)
    total = np.zeros_like(plane_max_m)
    u2 = velocity_m_s**2
    for s, wgt in zip(_S_NODES, _S_WEIGHTS, strict=True):
        p = plane_max_m - span * s * s
        w = elastic_energy_J(geom, p, e_star_Pa, n_rows=n_rows)
        v = np.sqrt(np.maximum(u2 - 2.0 * w / mass_kg, 1e-300))
        total += wgt * s / v
    return np.asarray(4.0 * span * total)


def _contact_times(
    geom: ContactGeometry,
    planes_m: FloatArray,
    mass_kg: float,
    velocity_m_s: Sequence[float] | FloatArray,
    e_star_Pa: float,
    n_rows: int,
) -> FloatArray:
    """:func:`contact_time_s` by the compiled kernel for each row g of ``planes_m`` (G, m), at
    ``velocity_m_s[g]``; ``n_rows`` bounds the touching rows of every plane row. (G, m) (s)."""
    kernel = kernels.get("contact_time")
    assert kernel is not None
    out = np.empty(planes_m.shape)
    kernel(
        geom.lowest_m, geom.sqrt_tip_m, geom.core_radius_m, planes_m,
        np.ascontiguousarray(geom.first_contact_m()), min(n_rows, geom.lowest_m.shape[0]),
        float(mass_kg), np.array([float(u) ** 2 for u in velocity_m_s]), float(e_star_Pa),
        geom.flat, _S_NODES, _S_WEIGHTS, out,
    )  # fmt: skip
    return out


#: Velocities whose contact states one compiled pass evaluates (bounded scratch memory).
_VELOCITY_GROUP = 8


def _store_states(
    out: dict[str, FloatArray],
    cols: slice,
    st: dict[str, FloatArray],
    planes: FloatArray,
    first: FloatArray,
) -> None:
    """Write (G, n_surfaces) contact states into the (n_surfaces, n_velocities) results."""
    out["real_area_m2"][:, cols] = st["real_area_m2"].T
    out["macro_area_m2"][:, cols] = st["macro_area_m2"].T
    out["apparent_area_m2"][:, cols] = st["apparent_area_m2"].T
    out["max_force_N"][:, cols] = st["force_N"].T
    out["n_flattened"][:, cols] = st["n_flattened"].T
    fz = st["force_N"]
    out["beyond_hertz_fraction"][:, cols] = np.where(
        fz > 0, st["beyond_hertz_force_N"] / np.where(fz > 0, fz, 1.0), 0.0
    ).T
    out["plane_max_m"][:, cols] = planes.T
    out["max_compression_m"][:, cols] = (planes - first).T


def impact_state(
    geom: ContactGeometry,
    mass_kg: float,
    velocity_m_s: FloatArray,
    e_star_Pa: float,
    micro: MicroModel,
    *,
    with_time: bool = True,
) -> dict[str, FloatArray]:
    """Impact results for every surface of ``geom`` at each velocity (energy solve).

    Returns
    -------
    dict of ndarray (n_surfaces, n_velocities)
        ``real_area_m2``, ``macro_area_m2``, ``apparent_area_m2``, ``max_compression_m``,
        ``max_force_N``, ``contact_time_s`` (if ``with_time``), ``plane_max_m``,
        ``n_flattened``, ``beyond_hertz_fraction`` (of the load at p_max, carried by asperities
        beyond the Hertz range, see :func:`roughcharge.core.contact.contact_state`).
    """
    n_s = geom.core_radius_m.shape[0]
    keys = (
        "real_area_m2",
        "macro_area_m2",
        "apparent_area_m2",
        "max_compression_m",
        "max_force_N",
        "contact_time_s",
        "plane_max_m",
        "n_flattened",
        "beyond_hertz_fraction",
    )
    out = {key: np.zeros((n_s, len(velocity_m_s))) for key in keys}
    first = geom.first_contact_m()
    p_prev: FloatArray | None = None
    e_prev = 0.0
    terms = single_term_coefficients(geom, e_star_Pa) if geom.lowest_m.shape[0] else None
    vels = np.asarray(velocity_m_s, dtype=float)
    planes = np.empty((vels.size, n_s))
    for j, u in enumerate(vels):
        ek = 0.5 * mass_kg * u * u
        upper = None
        if p_prev is not None and ek > e_prev:
            # W^(2/5) is convex with W(first) = 0: the chord through the previous root,
            # extended, lies below it, so this is an upper bound of the new root.
            upper = first + (p_prev - first) * (ek / e_prev) ** 0.4
        planes[j] = p_prev = solve_max_plane(geom, ek, e_star_Pa, upper_m=upper, single_terms=terms)
        e_prev = ek
    if kernels.get("contact_terms") is not None and kernels.get("contact_time") is not None:
        # compiled: the states (and contact times) of several velocities per kernel pass
        for g0 in range(0, vels.size, _VELOCITY_GROUP):
            g1 = min(g0 + _VELOCITY_GROUP, vels.size)
            group = planes[g0:g1]
            n_rows = _rows_below(geom, np.max(group, axis=0))
            st = contact_states(geom, group, e_star_Pa, micro, n_rows=n_rows)
            _store_states(out, slice(g0, g1), st, group, first)
            if with_time:
                t = _contact_times(geom, group, mass_kg, vels[g0:g1], e_star_Pa, n_rows)
                out["contact_time_s"][:, g0:g1] = t.T
        return out
    for j, u in enumerate(vels):
        p = planes[j]
        st = contact_state(geom, p, e_star_Pa, micro, n_rows=_rows_below(geom, p))
        _store_states(out, slice(j, j + 1), {k: v[None] for k, v in st.items()}, p[None], first)
        if with_time:
            out["contact_time_s"][:, j] = contact_time_s(geom, p, mass_kg, float(u), e_star_Pa)
    return out


def leapfrog_impact(
    geom: ContactGeometry,
    mass_kg: float,
    velocity_m_s: float,
    e_star_Pa: float,
    *,
    steps_per_contact: int = 4000,
) -> dict[str, FloatArray]:
    """Reference: integrate m p'' = -F(p) with the leapfrog (kick-drift-kick) scheme (paper §2.3).

    The particle touches at p_first with velocity u toward the wall. The time step is the Hertz
    contact time of the core (or of the first asperity on a flat core) divided by
    ``steps_per_contact``. The maximum is refined by a parabola through the three samples around
    the turning point; the contact ends when p falls back below p_first (linear interpolation).

    Returns
    -------
    dict of ndarray (n_surfaces,)
        ``plane_max_m``, ``max_compression_m``, ``contact_time_s``, ``steps``.
    """
    n_s = geom.core_radius_m.shape[0]
    first = geom.first_contact_m()
    r_ref = geom.tip_radius_m[0] if geom.flat else geom.core_radius_m
    t_est = 2.868 * (mass_kg**2 / (r_ref * e_star_Pa**2 * velocity_m_s)) ** 0.2
    dt = float(np.min(t_est)) / steps_per_contact
    k_bound = 8.0 / 15.0 * e_star_Pa
    ek = 0.5 * mass_kg * velocity_m_s**2
    p_bound = np.max(
        first
        + (
            ek
            / (
                k_bound
                * np.sqrt(np.max(geom.tip_radius_m[:1]) if geom.flat else geom.core_radius_m)
            )
        )
        ** 0.4
    )
    n_rows = int(np.max(np.sum(geom.lowest_m < p_bound, axis=0))) if geom.lowest_m.shape[0] else 0
    p = first.copy()
    v = np.full(n_s, float(velocity_m_s))
    _, f = load_sums(geom, p, e_star_Pa, n_rows=n_rows)
    acc = -f / mass_kg
    p_hist = [p.copy(), p.copy()]
    pmax = np.full(n_s, -np.inf)
    t_end = np.full(n_s, np.nan)
    active = np.ones(n_s, dtype=bool)
    step = 0
    max_steps = 50 * steps_per_contact
    while active.any() and step < max_steps:
        v_half = v + 0.5 * dt * acc
        p_new = p + dt * v_half
        _, f = load_sums(geom, p_new, e_star_Pa, n_rows=n_rows)
        acc = -f / mass_kg
        v = v_half + 0.5 * dt * acc
        step += 1
        # turning point: p_hist[-1] is a local maximum sample
        p0, p1 = p_hist[-2], p_hist[-1]
        turn = active & (p1 >= p0) & (p1 > p_new) & ~np.isfinite(pmax)
        if turn.any():
            denom = p0 - 2 * p1 + p_new
            with np.errstate(invalid="ignore", divide="ignore"):
                peak = p1 - 0.125 * (p_new - p0) ** 2 / np.where(denom != 0, denom, -1e-300)
            pmax = np.where(turn, peak, pmax)
        out_now = active & (p_new < first) & np.isfinite(pmax)
        if out_now.any():
            frac = (p - first) / (p - p_new)
            t_end = np.where(out_now, (step - 1 + frac) * dt, t_end)
            active &= ~out_now
        p_hist = [p_hist[-1], p_new.copy()]
        p = p_new
    return {
        "plane_max_m": pmax,
        "max_compression_m": pmax - first,
        "contact_time_s": t_end,
        "steps": np.full(n_s, float(step)),
    }


def solve_plane_for_load(
    geom: ContactGeometry,
    load_N: float,
    e_star_Pa: float,
    *,
    rtol: float = 1e-12,
    max_iter: int = 80,
) -> FloatArray:
    """Plane position (m) at which the total contact force equals ``load_N`` (static contact).

    Used for the plate experiments of paper §3.2 (constant normal load, mechanical
    equilibrium). F^(2/3) is the ℓ_(3/2) norm of the convex functions (c_i (p - l_i)_+), hence
    convex: Newton from the single-term upper bound converges monotonically.

    Parameters
    ----------
    geom : ContactGeometry
        Usually a flat core (:func:`roughcharge.core.contact.wrap_on_core` with ``None``).
    load_N : float
        Normal load (N), > 0.
    e_star_Pa : float
        Effective modulus (Pa).
    """
    if not load_N > 0:
        raise ValueError(f"load_N must be > 0, got {load_N}")
    k = 4.0 / 3.0 * e_star_Pa
    head = min(geom.lowest_m.shape[0], 64)
    p = np.full(geom.core_radius_m.shape[0], np.inf)
    if head:
        p = np.min(
            geom.lowest_m[:head]
            + (load_N / (k * np.sqrt(np.maximum(geom.tip_radius_m[:head], 1e-300)))) ** (2.0 / 3.0),
            axis=0,
        )
    if not geom.flat:
        p = np.minimum(p, (load_N / (k * np.sqrt(geom.core_radius_m))) ** (2.0 / 3.0))
    first = geom.first_contact_m()
    n_rows = _rows_below(geom, p)
    todo = np.arange(p.size)
    low_all = geom.lowest_m[:n_rows]
    tip_all = geom.tip_radius_m[:n_rows]
    for _ in range(max_iter):
        if todo.size == 0:
            break
        pt = p[todo]
        d = np.maximum(pt[None, :] - low_all[:, todo], 0.0)
        c = e_star_Pa * np.sqrt(tip_all[:, todo])
        f = (4.0 / 3.0) * np.sum(c * d * np.sqrt(d), axis=0)
        df = 2.0 * np.sum(c * np.sqrt(d), axis=0)
        if not geom.flat:
            dp = np.maximum(pt, 0.0)
            cc = e_star_Pa * np.sqrt(geom.core_radius_m[todo])
            f = f + (4.0 / 3.0) * cc * dp * np.sqrt(dp)
            df = df + 2.0 * cc * np.sqrt(dp)
        step = 1.5 * f * (1.0 - (load_N / f) ** (2.0 / 3.0)) / df
        p[todo] = pt - step
        done = np.abs(step) <= rtol * np.maximum(pt - first[todo], 1e-300)
        todo = todo[~done]
    return np.asarray(p, dtype=float)
