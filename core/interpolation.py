"""Log-log interpolation of roughcharge lookup tables and the per-collision charge rule.

This module depends on **numpy only** and imports nothing from the project, so that it can
be copied as a single file into a client (DEM/CFD coupling code, the Python client's local
mode). The service uses exactly this implementation too.

Tables are sampled on a grid of particle radius r (m, axis 0) × normal impact velocity u
(m/s, axis 1). Interpolation is bilinear in (ln r, ln u):

* on ln|f| when every value of the field is non-zero and of one sign (the sign is kept):
  a local power law ``f ∝ r^a u^b`` per cell — contact areas and charges of Hertz-like
  contacts are power laws, so this is exact for them;
* linear in f (still over ln r, ln u) for a field with a zero or with both signs anywhere
  (counts and fractions such as ``flattened_asperities_mean``). The choice is made per
  field, not per cell: mixing the two across a shared cell edge would make the interpolant
  jump there (geometric vs. arithmetic mean along the edge). A cell with a zero corner is
  therefore always linear.

Both variants are continuous, reproduce the nodes exactly (up to round-off) and are
monotone along each axis between nodes whose values are monotone along that axis
(bilinear weights are non-negative and ``exp`` is increasing).

Out-of-range policy (``out_of_range``):

``"clamp"`` (default)
    queries outside the grid are moved to the nearest grid edge (the table's edge value is
    returned); ``flags=True`` reports which queries were clamped.
``"error"``
    raise :class:`InterpolationInputError` naming the field and the first offending index.
``"extrapolate"``
    continue the edge cell's local power law (log-log linear) beyond the grid.

The charge rule is the repeated-impact condenser model of Matsusaka et al. (2010) as used
by Jantač et al. (PHYSICS.md §6): ``Δq = σ_q A_r (1 − q/q_∞)``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "OUT_OF_RANGE_POLICIES",
    "PAIR_AXES",
    "InterpolationInputError",
    "PairTableInterpolator",
    "PreparedTable",
    "TableInterpolator",
    "charge_collisions",
    "charge_pair_collisions",
    "pair_charge_transfer",
]

OUT_OF_RANGE_POLICIES = ("clamp", "error", "extrapolate")
"""Accepted values of ``out_of_range``."""

_CHUNK = 1 << 14
"""Queries are processed in chunks of this many elements so temporaries stay in cache."""

FloatArray = NDArray[np.float64]


class InterpolationInputError(ValueError):
    """A query value is invalid (non-positive, non-finite, out of range under ``"error"``).

    Parameters
    ----------
    field : str
        Name of the offending input, e.g. ``"normal_velocity_m_s"``.
    message : str
        What is wrong.
    index : int, optional
        Flat index of the first offending element.
    """

    def __init__(self, field: str, message: str, index: int | None = None) -> None:
        self.field = field
        self.index = index
        where = field if index is None else f"{field}[{index}]"
        self.message = f"{where}: {message}"
        super().__init__(self.message)


def _check_axis(name: str, values: ArrayLike) -> FloatArray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1 or arr.size < 1:
        raise InterpolationInputError(name, "must be a non-empty 1-D array")
    bad = ~(np.isfinite(arr) & (arr > 0))
    if bad.any():
        i = int(np.argmax(bad))
        raise InterpolationInputError(name, f"must be finite and > 0, got {arr[i]}", i)
    if arr.size > 1 and not np.all(np.diff(arr) > 0):
        i = int(np.argmax(~(np.diff(arr) > 0))) + 1
        raise InterpolationInputError(name, "must be strictly ascending", i)
    return arr


def _flat(values: ArrayLike) -> FloatArray:
    """Contiguous float64 1-D view (or copy) of a query array."""
    return np.ascontiguousarray(values, dtype=np.float64).reshape(-1)


def _check_chunk(name: str, chunk: FloatArray, offset: int) -> None:
    """Raise naming ``name`` and the global index unless every element is finite and > 0."""
    if chunk.size and chunk.min() > 0 and chunk.max() < np.inf:  # NaN fails both tests
        return
    ok = chunk > 0
    ok &= chunk < np.inf
    if not ok.all():
        i = int(np.argmin(ok))
        raise InterpolationInputError(name, f"must be finite and > 0, got {chunk[i]}", offset + i)


def _reindexed(exc: InterpolationInputError, offset: int) -> InterpolationInputError:
    """The same error with its index shifted by a chunk offset."""
    msg = exc.message.split(": ", 1)[1] if ": " in exc.message else exc.message
    return InterpolationInputError(exc.field, msg, (exc.index or 0) + offset)


class _Axis:
    """One grid axis (ascending nodes) with fast cell location in log space.

    Log-uniform axes (``geomspace`` grids) locate cells arithmetically. Other axes use a
    uniform look-up table over ln(x) whose bins are narrower than the narrowest cell, so
    each bin holds at most one node and one comparison corrects the guess; this avoids
    the branch-heavy ``searchsorted`` on unsorted queries.
    """

    _MAX_LUT = 1 << 20

    def __init__(self, name: str, nodes: FloatArray) -> None:
        self.name = name
        self.nodes = nodes
        self.log_nodes = np.log(nodes)
        self.n = int(nodes.size)
        self.lo = float(self.log_nodes[0])
        self.hi = float(self.log_nodes[-1])
        self.uniform = False
        self.lut: NDArray[np.intp] | None = None
        if self.n < 2:
            return
        steps = np.diff(self.log_nodes)
        self.inv_width = 1.0 / steps
        self.uniform = bool(np.allclose(steps, steps[0], rtol=1e-9, atol=0.0))
        self.inv_step = float(1.0 / steps[0])
        if not self.uniform:
            n_bins = int(np.ceil((self.hi - self.lo) / float(steps.min()))) + 1
            if n_bins <= self._MAX_LUT:
                self.inv_bin = (n_bins - 1) / (self.hi - self.lo)
                starts = self.lo + np.arange(n_bins) / self.inv_bin
                lut = np.searchsorted(self.log_nodes, starts, side="right") - 1
                self.lut = np.clip(lut, 0, self.n - 2).astype(np.intp)
                self.n_bins = n_bins
                # upper boundary of cell i; +inf for the last cell (never step past it)
                self.next_guard = np.append(self.log_nodes[1:-1], np.inf)

    def locate(
        self,
        values: FloatArray,
        policy: str,
        out_of_range: NDArray[np.bool_] | None,
        work: _AxisWork | None = None,
    ) -> tuple[NDArray[np.intp], FloatArray]:
        """Cell index i (0 … n-2) and fractional position t in cell i (t in [0, 1] inside).

        For ``n == 1`` the axis is degenerate: i = 0 and t = 0 everywhere. The results are
        views into ``work`` (fresh arrays without it): reusing buffers avoids the page
        faults of fresh allocations, which dominate otherwise.
        """
        m = values.size
        w = work if work is not None else _AxisWork(m)
        pos, cellf, idx = w.pos[:m], w.cellf[:m], w.idx[:m]
        logv = np.log(values, out=pos)
        if out_of_range is not None or policy == "error":
            outside = logv < self.lo
            outside |= logv > self.hi
            if policy == "error" and outside.any():
                k = int(np.argmax(outside))
                raise InterpolationInputError(
                    self.name,
                    f"{values[k]} is outside the table range [{self.nodes[0]}, {self.nodes[-1]}]",
                    k,
                )
            if out_of_range is not None:
                out_of_range |= outside
        if self.n == 1:
            idx[:] = 0
            pos[:] = 0.0
            return idx, pos
        if policy != "extrapolate":
            np.clip(logv, self.lo, self.hi, out=logv)
        if self.uniform:
            pos -= self.lo
            pos *= self.inv_step
            np.floor(pos, out=cellf)
            np.minimum(cellf, self.n - 2, out=cellf)
            if policy == "extrapolate":
                np.maximum(cellf, 0.0, out=cellf)
            pos -= cellf
            idx[:] = cellf  # exact: small non-negative integers
            return idx, pos
        if self.lut is not None:
            np.subtract(logv, self.lo, out=cellf)
            cellf *= self.inv_bin
            np.clip(cellf, 0.0, self.n_bins - 1, out=cellf)
            bins = w.bins[:m]
            bins[:] = cellf
            np.take(self.lut, bins, out=idx, mode="clip")
            np.take(self.next_guard, idx, out=cellf, mode="clip")
            step_up = np.greater_equal(logv, cellf, out=w.flag[:m])
            idx += step_up
        else:
            idx[:] = np.searchsorted(self.log_nodes, logv, side="right") - 1
            np.clip(idx, 0, self.n - 2, out=idx)
        np.take(self.log_nodes, idx, out=cellf, mode="clip")
        logv -= cellf
        np.take(self.inv_width, idx, out=cellf, mode="clip")
        logv *= cellf
        return idx, logv


class _AxisWork:
    """Reusable buffers of one axis for one chunk of queries."""

    def __init__(self, n: int) -> None:
        self.pos = np.empty(n)
        self.cellf = np.empty(n)
        self.idx = np.empty(n, dtype=np.intp)
        self.bins = np.empty(n, dtype=np.intp)
        self.flag = np.empty(n, dtype=bool)


class _Work:
    """Buffers for locating and evaluating one chunk (radius axis, velocity axis, cells)."""

    def __init__(self, n: int) -> None:
        self.r = _AxisWork(n)
        self.u = _AxisWork(n)
        self.cell = np.empty(n, dtype=np.intp)
        self.tmp = np.empty(n)


def _cell_coefficients(values: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Per-cell bilinear coefficients of a (R, V) field.

    Returns ``coef`` of shape (4, n_cells) such that inside cell (i, j) with fractional
    positions (s, t) the interpolant is ``g = c0 + c1 s + c2 t + c3 s t`` and ``mode`` of
    shape (n_cells,): +1 / -1 where g is ln|f| with that sign, 0 where g is f itself
    (the same in every cell of a field).
    Degenerate axes (one node) are padded so that every query still finds a cell.
    """
    f = np.asarray(values, dtype=np.float64)
    if f.shape[0] == 1:
        f = np.concatenate([f, f], axis=0)
    if f.shape[1] == 1:
        f = np.concatenate([f, f], axis=1)
    f00, f10 = f[:-1, :-1], f[1:, :-1]
    f01, f11 = f[:-1, 1:], f[1:, 1:]
    corners = np.stack([f00, f10, f01, f11])
    # one rule per field (see the module docstring): continuity across cell edges
    sign = 1.0 if bool(np.all(f > 0)) else (-1.0 if bool(np.all(f < 0)) else 0.0)
    g = np.log(np.abs(corners)) if sign != 0.0 else corners
    g00, g10, g01, g11 = g
    coef = np.stack([g00, g10 - g00, g01 - g00, g11 - g10 - g01 + g00])
    mode = np.full(coef[0].size, sign)
    return np.ascontiguousarray(coef.reshape(4, -1)), mode


def _evaluate_cells(
    coef: FloatArray,
    mode: FloatArray,
    same: float | None,
    cell: NDArray[np.intp],
    s: FloatArray,
    t: FloatArray,
    out: FloatArray,
    tmp: FloatArray | None = None,
) -> None:
    """Bilinear polynomial of cells ``cell`` at (s, t) into ``out``, then exp where log-mode.

    ``tmp`` is a scratch buffer of the same length (allocated if not given).
    """
    c0, c1, c2, c3 = coef
    tmp = np.empty(cell.size) if tmp is None else tmp[: cell.size]
    # g = ((c3 s + c2) t + c0) + c1 s: one 1-D gather per coefficient into reused buffers;
    # this exact operation order is shared with the OpenFOAM client (roughChargeTable.C)
    np.take(c3, cell, out=tmp, mode="clip")
    tmp *= s
    np.take(c2, cell, out=out, mode="clip")
    tmp += out
    tmp *= t
    np.take(c0, cell, out=out, mode="clip")
    tmp += out
    np.take(c1, cell, out=out, mode="clip")
    out *= s
    out += tmp
    if same is not None:
        if same != 0.0:
            np.exp(out, out=out)
            if same < 0:
                np.negative(out, out=out)
        return
    m = mode[cell]
    logcells = m != 0
    out[logcells] = m[logcells] * np.exp(out[logcells])


class TableInterpolator:
    """Bilinear interpolation in (ln r, ln u) of fields tabulated over (radius, velocity).

    Parameters
    ----------
    radius_m : array_like, shape (R,)
        Strictly ascending particle radii (m), the table's axis 0.
    velocity_m_s : array_like, shape (V,)
        Strictly ascending normal impact velocities (m/s), the table's axis 1.
    fields : mapping of str to array_like of shape (R, V)
        The tabulated quantities (SI units as named, e.g. ``real_contact_area_m2_mean``).
        Non-finite values are not allowed.
    out_of_range : {"clamp", "error", "extrapolate"}
        Policy for queries outside the grid (see the module docstring).

    Notes
    -----
    Per-cell coefficients are precomputed, so one query costs a few vector passes over
    cache-sized chunks: two logarithms, the cell lookup (arithmetic on log-uniform axes, a
    uniform look-up table in ln x otherwise), four 1-D gathers, the bilinear polynomial and
    one ``exp``.
    """

    def __init__(
        self,
        radius_m: ArrayLike,
        velocity_m_s: ArrayLike,
        fields: Mapping[str, ArrayLike],
        out_of_range: str = "clamp",
    ) -> None:
        if out_of_range not in OUT_OF_RANGE_POLICIES:
            raise InterpolationInputError(
                "out_of_range", f"must be one of {OUT_OF_RANGE_POLICIES}, got {out_of_range!r}"
            )
        self.out_of_range = out_of_range
        self.radius = _Axis("radius_m", _check_axis("radius_m", radius_m))
        self.velocity = _Axis("normal_velocity_m_s", _check_axis("velocity_m_s", velocity_m_s))
        self._n_v_cells = max(self.velocity.n - 1, 1)
        self._coef: dict[str, FloatArray] = {}
        self._mode: dict[str, FloatArray] = {}
        self._all_same: dict[str, float | None] = {}
        shape = (self.radius.n, self.velocity.n)
        for name, values in fields.items():
            arr = np.asarray(values, dtype=np.float64)
            if arr.shape != shape:
                raise InterpolationInputError(
                    name, f"must have shape {shape} (radius, velocity), got {arr.shape}"
                )
            if not np.all(np.isfinite(arr)):
                i = int(np.argmax(~np.isfinite(arr.reshape(-1))))
                raise InterpolationInputError(name, "table values must be finite", i)
            coef, mode = _cell_coefficients(arr)
            self._coef[name] = coef
            self._mode[name] = mode
            m0 = float(mode[0])
            self._all_same[name] = m0 if np.all(mode == m0) else None

    @property
    def fields(self) -> tuple[str, ...]:
        """Names of the interpolated fields."""
        return tuple(self._coef)

    def _locate(
        self,
        r: FloatArray,
        u: FloatArray,
        flags: NDArray[np.bool_] | None,
        work: _Work | None = None,
    ) -> tuple[NDArray[np.intp], FloatArray, FloatArray]:
        w = work if work is not None else _Work(r.size)
        ir, s = self.radius.locate(r, self.out_of_range, flags, w.r)
        iu, t = self.velocity.locate(u, self.out_of_range, flags, w.u)
        cell = np.multiply(ir, self._n_v_cells, out=w.cell[: r.size])
        cell += iu
        return cell, s, t

    def _evaluate(
        self,
        name: str,
        cell: NDArray[np.intp],
        s: FloatArray,
        t: FloatArray,
        out: FloatArray,
        tmp: FloatArray | None = None,
    ) -> None:
        _evaluate_cells(
            self._coef[name], self._mode[name], self._all_same[name], cell, s, t, out, tmp
        )

    def _chunks(
        self, r: FloatArray, u: FloatArray, flags: NDArray[np.bool_] | None
    ) -> Iterator[tuple[int, int, NDArray[np.intp], FloatArray, FloatArray, FloatArray]]:
        """Validated, located chunks ``(a, b, cell, s, t, tmp)`` of flat query arrays.

        ``cell``, ``s``, ``t`` and the scratch buffer ``tmp`` are reused between chunks.
        """
        work = _Work(min(r.size, _CHUNK))
        for a in range(0, r.size, _CHUNK):
            b = min(a + _CHUNK, r.size)
            rc, uc = r[a:b], u[a:b]
            _check_chunk("radius_m", rc, a)
            _check_chunk("normal_velocity_m_s", uc, a)
            try:
                cell, s, t = self._locate(rc, uc, None if flags is None else flags[a:b], work)
            except InterpolationInputError as exc:
                raise _reindexed(exc, a) from None
            yield a, b, cell, s, t, work.tmp[: b - a]

    def __call__(
        self,
        radius_m: ArrayLike,
        normal_velocity_m_s: ArrayLike,
        names: tuple[str, ...] | list[str] | None = None,
        *,
        flags: bool = False,
    ) -> dict[str, FloatArray]:
        """Interpolate fields at query points.

        Parameters
        ----------
        radius_m, normal_velocity_m_s : array_like
            Query radii (m) and normal impact velocities (m/s), broadcast together;
            every element must be finite and > 0.
        names : sequence of str, optional
            Fields to evaluate (default all).
        flags : bool
            Also return ``"out_of_range"``: True where a query lay outside the grid.

        Returns
        -------
        dict of str to ndarray
            One float64 array per field, in the broadcast shape of the inputs.

        Raises
        ------
        InterpolationInputError
            Naming the field and index of the first invalid query.
        """
        r_in, u_in = np.broadcast_arrays(
            np.asarray(radius_m, dtype=np.float64), np.asarray(normal_velocity_m_s, np.float64)
        )
        shape = r_in.shape
        r, u = _flat(r_in), _flat(u_in)
        wanted = self.fields if names is None else tuple(names)
        for name in wanted:
            if name not in self._coef:
                raise InterpolationInputError("names", f"unknown field {name!r}")
        result = {name: np.empty(r.size) for name in wanted}
        flag_arr = np.zeros(r.size, dtype=bool) if flags else None
        for a, b, cell, s, t, tmp in self._chunks(r, u, flag_arr):
            for name in wanted:
                self._evaluate(name, cell, s, t, result[name][a:b], tmp)
        out = {name: v.reshape(shape) for name, v in result.items()}
        if flag_arr is not None:
            out["out_of_range"] = flag_arr.reshape(shape)
        return out


class _QuantileStack:
    """Per-cell coefficients of every quantile node, stacked: entry k·n_cells + cell."""

    def __init__(
        self,
        table_arrays: Mapping[str, Any],
        radius: FloatArray,
        velocity: FloatArray,
        policy: str,
    ) -> None:
        needed = ("real_contact_area_m2_quantiles", "quantile_levels")
        if any(key not in table_arrays for key in needed):
            raise InterpolationInputError(
                "mode",
                "'sample' needs real_contact_area_m2_quantiles and quantile_levels in the table",
            )
        levels = np.asarray(table_arrays["quantile_levels"], dtype=np.float64).reshape(-1)
        quant = np.asarray(table_arrays["real_contact_area_m2_quantiles"], dtype=np.float64)
        if levels.size < 2 or not np.all(np.diff(levels) > 0):
            raise InterpolationInputError("quantile_levels", "need >= 2 strictly ascending levels")
        if quant.ndim != 3 or quant.shape[-1] != levels.size:
            raise InterpolationInputError(
                "real_contact_area_m2_quantiles",
                "must be (R, V, Q) with Q = len(quantile_levels)",
            )
        fields = {f"q{k}": quant[:, :, k] for k in range(levels.size)}
        interp = TableInterpolator(radius, velocity, fields, out_of_range=policy)
        self.levels = levels
        self.n_cells = interp._coef["q0"].shape[1]
        self.coef = np.ascontiguousarray(
            np.concatenate([interp._coef[f"q{k}"] for k in range(levels.size)], axis=1)
        )
        self.mode = np.concatenate([interp._mode[f"q{k}"] for k in range(levels.size)])
        m0 = float(self.mode[0])
        self.same: float | None = m0 if np.all(self.mode == m0) else None

    def node(
        self, k: NDArray[np.intp], cell: NDArray[np.intp], s: FloatArray, t: FloatArray
    ) -> FloatArray:
        """Quantile node k (per query) interpolated at the queries' (s, t) in ``cell``."""
        idx = k * self.n_cells
        idx += cell
        out = np.empty(cell.size)
        _evaluate_cells(self.coef, self.mode, self.same, idx, s, t, out)
        return out


class PreparedTable(Mapping[str, Any]):
    """Read-only table arrays whose interpolators are built once and reused.

    Pass it to :func:`charge_collisions` instead of the plain mapping when the same table
    answers many small batches (a service answering one collision per request): the
    per-cell coefficients are then computed on the first call only. The answers are
    identical to those for the plain mapping. The arrays must not change afterwards.

    Parameters
    ----------
    table_arrays : mapping
        Arrays of a roughcharge table (as for :func:`charge_collisions`).
    """

    def __init__(self, table_arrays: Mapping[str, Any]) -> None:
        self._arrays = dict(table_arrays)
        self._interpolators: dict[tuple[Any, ...], TableInterpolator] = {}
        self._stacks: dict[str, _QuantileStack] = {}

    def __getitem__(self, key: str) -> Any:
        return self._arrays[key]

    def __iter__(self) -> Any:
        return iter(self._arrays)

    def __len__(self) -> int:
        return len(self._arrays)

    def _axes(self) -> tuple[FloatArray, FloatArray]:
        return (
            np.asarray(self._arrays["radius_m"], dtype=np.float64),
            np.asarray(self._arrays["velocity_m_s"], dtype=np.float64),
        )

    def interpolator(self, fields: Mapping[str, Any], out_of_range: str) -> TableInterpolator:
        """The cached :class:`TableInterpolator` of ``fields`` (alias → array) and policy."""
        key = (tuple((k, id(v)) for k, v in fields.items()), out_of_range)
        interp = self._interpolators.get(key)
        if interp is None:
            radius, velocity = self._axes()
            interp = TableInterpolator(radius, velocity, fields, out_of_range=out_of_range)
            self._interpolators[key] = interp
        return interp

    def quantile_stack(self, out_of_range: str) -> _QuantileStack:
        """The cached quantile coefficients of ``mode="sample"``."""
        stack = self._stacks.get(out_of_range)
        if stack is None:
            radius, velocity = self._axes()
            stack = _QuantileStack(self._arrays, radius, velocity, out_of_range)
            self._stacks[out_of_range] = stack
        return stack


def charge_collisions(
    table_arrays: Mapping[str, Any],
    *,
    normal_velocity_m_s: ArrayLike,
    radius_m: ArrayLike,
    charge_C: ArrayLike | None = None,
    mode: str = "mean",
    seed: int = 0,
    out_of_range: str = "clamp",
    flags: bool = False,
) -> dict[str, FloatArray]:
    """Charge transferred in wall collisions, from a lookup table.

    Δq = σ_q A_r (1 − q/q_∞) (Matsusaka et al. 2010; Jantač et al. §2.4, PHYSICS.md §6),
    with σ_q the table's ``charge_density_C_m2`` (C/m²), A_r the real contact area (m²)
    and q_∞ the interpolated ``saturation_charge_C_mean`` (C). Where q_∞ = 0 the factor
    (1 − q/q_∞) is taken as 1.

    Parameters
    ----------
    table_arrays : mapping
        Arrays of a roughcharge table (``radius_m``, ``velocity_m_s``,
        ``real_contact_area_m2_mean``, ``saturation_charge_C_mean``,
        ``charge_density_C_m2``; for ``mode="sample"`` also
        ``real_contact_area_m2_quantiles`` and ``quantile_levels``).
    normal_velocity_m_s : array_like
        Normal component of the impact velocity (m/s), > 0.
    radius_m : array_like
        Particle (outer, mean-surface) radius (m), > 0; broadcast with the velocity.
    charge_C : array_like, optional
        Particle charge before the impact (C); default uncharged.
    mode : {"mean", "sample"}
        ``"mean"``: the ensemble-mean real contact area. ``"sample"``: one area per
        collision drawn from the table's quantile function (piecewise linear between the
        tabulated ``quantile_levels``, clamped to the extreme levels) with one uniform
        number per collision from ``numpy.random.default_rng(seed)``; reproducible.
    seed : int
        Seed of the sampler (``mode="sample"`` only).
    out_of_range : {"clamp", "error", "extrapolate"}
        Policy outside the table's grid (module docstring).
    flags : bool
        Also return ``"out_of_range"`` (bool per collision).

    Returns
    -------
    dict of str to ndarray
        ``delta_charge_C``, ``real_contact_area_m2`` (m²) and ``charge_after_C``
        (= charge_C + delta_charge_C), float64, in the broadcast input shape.

    Raises
    ------
    InterpolationInputError
        Naming the field and index of the first invalid element.
    """
    if mode not in ("mean", "sample"):
        raise InterpolationInputError("mode", f"must be 'mean' or 'sample', got {mode!r}")
    if out_of_range not in OUT_OF_RANGE_POLICIES:
        raise InterpolationInputError(
            "out_of_range", f"must be one of {OUT_OF_RANGE_POLICIES}, got {out_of_range!r}"
        )
    for key in ("radius_m", "velocity_m_s", "real_contact_area_m2_mean", "charge_density_C_m2"):
        if key not in table_arrays:
            raise InterpolationInputError("table", f"missing array {key!r}")
    u_in, r_in = np.broadcast_arrays(
        np.asarray(normal_velocity_m_s, dtype=np.float64), np.asarray(radius_m, np.float64)
    )
    shape = u_in.shape
    u, r = _flat(u_in), _flat(r_in)
    n = u.size
    q0: FloatArray | None = None
    if charge_C is not None:
        q_arr = np.asarray(charge_C, dtype=np.float64)
        try:
            q0 = _flat(np.broadcast_to(q_arr, shape))
        except ValueError:
            raise InterpolationInputError(
                "charge_C", f"shape {q_arr.shape} does not match the velocities' {shape}"
            ) from None
        bad = ~np.isfinite(q0)
        if bad.any():
            i = int(np.argmax(bad))
            raise InterpolationInputError("charge_C", f"must be finite, got {q0[i]}", i)
    sigma = float(np.asarray(table_arrays["charge_density_C_m2"], dtype=np.float64).reshape(-1)[0])
    radius = np.asarray(table_arrays["radius_m"], dtype=np.float64)
    velocity = np.asarray(table_arrays["velocity_m_s"], dtype=np.float64)
    fields: dict[str, Any] = {"A": table_arrays["real_contact_area_m2_mean"]}
    if q0 is not None:
        if "saturation_charge_C_mean" not in table_arrays:
            raise InterpolationInputError("table", "missing array 'saturation_charge_C_mean'")
        fields["Q"] = table_arrays["saturation_charge_C_mean"]
    if isinstance(table_arrays, PreparedTable):
        interp = table_arrays.interpolator(fields, out_of_range)
    else:
        interp = TableInterpolator(radius, velocity, fields, out_of_range=out_of_range)
    sampler: _QuantileStack | None = None
    if mode == "sample":
        if isinstance(table_arrays, PreparedTable):
            sampler = table_arrays.quantile_stack(out_of_range)
        else:
            sampler = _QuantileStack(table_arrays, radius, velocity, out_of_range)
        levels = sampler.levels
        uniform = np.random.default_rng(seed).random(n)
        # piecewise-linear inverse CDF between the tabulated levels, clamped to the extremes
        level_pos = np.interp(uniform, levels, np.arange(levels.size, dtype=np.float64))
        n_levels = levels.size
    area = np.empty(n)
    dq = np.empty(n)
    after = np.empty(n)
    flag_arr = np.zeros(n, dtype=bool) if flags else None
    q_sat = np.empty(min(n, _CHUNK)) if q0 is not None else None
    for a, b, cell, s, t, tmp in interp._chunks(r, u, flag_arr):
        area_c = area[a:b]
        if sampler is None:
            interp._evaluate("A", cell, s, t, area_c, tmp)
        else:
            pos = level_pos[a:b]
            j = np.minimum(pos.astype(np.intp), n_levels - 2)
            w = pos - j
            lo = sampler.node(j, cell, s, t)
            hi = sampler.node(j + 1, cell, s, t)
            hi -= lo
            hi *= w
            np.add(lo, hi, out=area_c)
        dq_c = np.multiply(area_c, sigma, out=dq[a:b])
        if q0 is not None and q_sat is not None:
            qs = q_sat[: b - a]
            interp._evaluate("Q", cell, s, t, qs, tmp)
            q_c = q0[a:b]
            factor = np.ones(b - a)
            nonzero = qs != 0
            with np.errstate(over="ignore", invalid="ignore"):
                np.divide(q_c, qs, out=factor, where=nonzero)
                np.subtract(1.0, factor, out=factor, where=nonzero)
                dq_c *= factor
                np.add(q_c, dq_c, out=after[a:b])
            bad = ~np.isfinite(after[a:b])
            if bad.any():
                k = int(np.argmax(bad))
                raise InterpolationInputError(
                    "charge_C",
                    f"{q_c[k]} C overflows the charge rule (|q/q_inf| too large)",
                    a + k,
                )
        else:
            after[a:b] = dq_c
    out = {
        "delta_charge_C": dq.reshape(shape),
        "real_contact_area_m2": area.reshape(shape),
        "charge_after_C": after.reshape(shape),
    }
    if flag_arr is not None:
        out["out_of_range"] = flag_arr.reshape(shape)
    return out


# ---------------------------------------------------------------------------
# particle-particle tables: (radius a, radius b, velocity) and the pair charge rule
# ---------------------------------------------------------------------------

VACUUM_PERMITTIVITY_F_m = 8.8541878128e-12
"""ε₀ (F/m), CODATA 2018."""

AIR_BREAKDOWN_FIELD_V_m = 3.0e6
"""Dielectric strength of air at ambient conditions (V/m)."""

PAIR_AXES = ("radius_m", "radius_b_m", "velocity_m_s")
"""Axes of a particle-particle table, in array order (axis 0, 1, 2)."""


def pair_charge_transfer(
    real_area_m2: ArrayLike,
    charge_density_C_m2: float,
    charge_a_C: ArrayLike,
    radius_a_m: ArrayLike,
    charge_b_C: ArrayLike,
    radius_b_m: ArrayLike,
) -> FloatArray:
    """Charge Δq_a (C) gained by particle a in a contact with b (``pp-condenser`` law).

    Δq_a = A_r [σ_ab − (η_a − η_b)], η = q / (4π R²), and Δq_b = −Δq_a. This is the
    condenser / work-function form of Laurentie et al. (2013) and Kolehmainen et al. (2018)
    as given in PHYSICS.md §9, Δq_a = (ε₀ A/δ_c)[(φ_b − φ_a)/e − E·n δ_c], with
    σ_ab = ε₀ (φ_b − φ_a)/(e δ_c) (C/m², calibrated) and the charges' own field at the contact
    E·n = (q_a/R_a² − q_b/R_b²)/(4π ε₀) (normal n from a to b): ε₀ A E·n = A (η_a − η_b), so δ_c
    cancels from the field term. Same material (σ_ab = 0) only equalises surface charge
    density; an uncharged same-material pair transfers nothing. The real contact area A_r is
    the one at maximum compression (charge flows while the area grows).

    Air breakdown bounds both particles, |q| ≤ ε₀ E_b 4π R² (PHYSICS.md §6): Δq_a is clipped
    to the interval that keeps both post-contact charges within their limits, so conservation
    Δq_a + Δq_b = 0 holds exactly. (A particle that already exceeds its limit gets the end of
    that interval nearest to it.)

    Parameters
    ----------
    real_area_m2 : array_like
        A_r of the contact (m²).
    charge_density_C_m2 : float
        σ_ab (C/m²): charge per real contact area gained by an uncharged a from an uncharged b.
    charge_a_C, charge_b_C : array_like
        Charges before the contact (C).
    radius_a_m, radius_b_m : array_like
        Particle radii (m).

    Returns
    -------
    ndarray
        Δq_a (C); Δq_b is its negation.
    """
    area = np.asarray(real_area_m2, dtype=np.float64)
    qa = np.asarray(charge_a_C, dtype=np.float64)
    qb = np.asarray(charge_b_C, dtype=np.float64)
    ra2 = np.square(np.asarray(radius_a_m, dtype=np.float64))
    rb2 = np.square(np.asarray(radius_b_m, dtype=np.float64))
    four_pi = 4.0 * np.pi
    dq = area * (charge_density_C_m2 - (qa / (four_pi * ra2) - qb / (four_pi * rb2)))
    k = VACUUM_PERMITTIVITY_F_m * AIR_BREAKDOWN_FIELD_V_m * four_pi
    cap_a, cap_b = k * ra2, k * rb2
    lo = np.maximum(-cap_a - qa, qb - cap_b)
    hi = np.minimum(cap_a - qa, qb + cap_b)
    return np.asarray(np.minimum(np.maximum(dq, lo), hi))


def _trilinear_prepare(values: FloatArray) -> tuple[FloatArray, float]:
    """ln|f| (or f) of a (A, B, V) field, degenerate axes padded, and the field's mode."""
    f = np.asarray(values, dtype=np.float64)
    for axis in range(3):
        if f.shape[axis] == 1:
            f = np.concatenate([f, f], axis=axis)
    sign = 1.0 if bool(np.all(f > 0)) else (-1.0 if bool(np.all(f < 0)) else 0.0)
    g = np.log(np.abs(f)) if sign != 0.0 else f
    return np.ascontiguousarray(g), sign


class PairTableInterpolator:
    """Trilinear interpolation in (ln r_a, ln r_b, ln u) of a particle-particle table.

    The same rules as :class:`TableInterpolator`, one axis more: on ln|f| for a field of one
    sign without zeros (a local power law in each of r_a, r_b and u), else on f; exact at the
    nodes (round-off) and monotone along each axis between nodes whose values are monotone
    (the trilinear weights are non-negative, ``exp`` is increasing). Out-of-range policies as
    for :class:`TableInterpolator`.

    Parameters
    ----------
    radius_m, radius_b_m, velocity_m_s : array_like
        Strictly ascending axes: radius of a (m), radius of b (m), normal relative velocity
        (m/s).
    fields : mapping of str to array_like of shape (A, B, V)
    out_of_range : {"clamp", "error", "extrapolate"}
    """

    def __init__(
        self,
        radius_m: ArrayLike,
        radius_b_m: ArrayLike,
        velocity_m_s: ArrayLike,
        fields: Mapping[str, ArrayLike],
        out_of_range: str = "clamp",
    ) -> None:
        if out_of_range not in OUT_OF_RANGE_POLICIES:
            raise InterpolationInputError(
                "out_of_range", f"must be one of {OUT_OF_RANGE_POLICIES}, got {out_of_range!r}"
            )
        self.out_of_range = out_of_range
        self.axes = (
            _Axis("radius_m", _check_axis("radius_m", radius_m)),
            _Axis("radius_b_m", _check_axis("radius_b_m", radius_b_m)),
            _Axis("normal_velocity_m_s", _check_axis("velocity_m_s", velocity_m_s)),
        )
        shape = tuple(a.n for a in self.axes)
        self._g: dict[str, FloatArray] = {}
        self._sign: dict[str, float] = {}
        for name, values in fields.items():
            arr = np.asarray(values, dtype=np.float64)
            if arr.shape != shape:
                raise InterpolationInputError(
                    name,
                    f"must have shape {shape} (radius_m, radius_b_m, velocity), got {arr.shape}",
                )
            if not np.all(np.isfinite(arr)):
                i = int(np.argmax(~np.isfinite(arr.reshape(-1))))
                raise InterpolationInputError(name, "table values must be finite", i)
            g, sign = _trilinear_prepare(arr)
            self._g[name] = g.reshape(-1)
            self._sign[name] = sign
        self._strides = (
            max(shape[1], 2) * max(shape[2], 2),
            max(shape[2], 2),
        )

    @property
    def fields(self) -> tuple[str, ...]:
        """Names of the interpolated fields."""
        return tuple(self._g)

    def locate(
        self,
        radius_m: FloatArray,
        radius_b_m: FloatArray,
        velocity_m_s: FloatArray,
        flags: NDArray[np.bool_] | None = None,
    ) -> tuple[NDArray[np.intp], tuple[FloatArray, FloatArray, FloatArray]]:
        """Flat index of each query's cell corner (0, 0, 0) and the fractions (s, t, w)."""
        parts = []
        for axis, values in zip(self.axes, (radius_m, radius_b_m, velocity_m_s), strict=True):
            _check_chunk(axis.name, values, 0)
            idx, frac = axis.locate(values, self.out_of_range, flags)
            parts.append((idx.copy(), frac.copy()))
        (i, s), (j, t), (k, w) = parts
        base = i * self._strides[0] + j * self._strides[1] + k
        return base, (s, t, w)

    def evaluate(
        self,
        name: str,
        base: NDArray[np.intp],
        fractions: tuple[FloatArray, FloatArray, FloatArray],
    ) -> FloatArray:
        """Field ``name`` at located queries (see :meth:`locate`)."""
        g = self._g[name]
        s, t, w = fractions
        sa, sb = self._strides
        acc = np.zeros(base.size)
        for di, wi in ((0, 1.0 - s), (1, s)):
            for dj, wj in ((0, 1.0 - t), (1, t)):
                wij = wi * wj
                off = di * sa + dj * sb
                g0 = np.take(g, base + off, mode="clip")
                g1 = np.take(g, base + off + 1, mode="clip")
                acc += wij * (g0 + w * (g1 - g0))
        sign = self._sign[name]
        if sign != 0.0:
            acc = np.exp(acc)
            if sign < 0:
                acc = -acc
        return acc

    def __call__(
        self,
        radius_m: ArrayLike,
        radius_b_m: ArrayLike,
        normal_velocity_m_s: ArrayLike,
        names: tuple[str, ...] | list[str] | None = None,
        *,
        flags: bool = False,
    ) -> dict[str, FloatArray]:
        """Interpolate fields at query points (broadcast inputs; see :class:`TableInterpolator`)."""
        ra, rb, u = np.broadcast_arrays(
            np.asarray(radius_m, dtype=np.float64),
            np.asarray(radius_b_m, dtype=np.float64),
            np.asarray(normal_velocity_m_s, dtype=np.float64),
        )
        shape = ra.shape
        wanted = self.fields if names is None else tuple(names)
        for name in wanted:
            if name not in self._g:
                raise InterpolationInputError("names", f"unknown field {name!r}")
        flag_arr = np.zeros(ra.size, dtype=bool) if flags else None
        base, fr = self.locate(_flat(ra), _flat(rb), _flat(u), flag_arr)
        out = {name: self.evaluate(name, base, fr).reshape(shape) for name in wanted}
        if flag_arr is not None:
            out["out_of_range"] = flag_arr.reshape(shape)
        return out


def _flat_charge(name: str, value: ArrayLike | None, shape: tuple[int, ...]) -> FloatArray:
    """A finite charge array broadcast to ``shape`` (zeros if None), flattened."""
    if value is None:
        return np.zeros(int(np.prod(shape)))
    arr = np.asarray(value, dtype=np.float64)
    try:
        flat = _flat(np.broadcast_to(arr, shape))
    except ValueError:
        raise InterpolationInputError(
            name, f"shape {arr.shape} does not match the velocities' {shape}"
        ) from None
    bad = ~np.isfinite(flat)
    if bad.any():
        i = int(np.argmax(bad))
        raise InterpolationInputError(name, f"must be finite, got {flat[i]}", i)
    return flat


def charge_pair_collisions(
    table_arrays: Mapping[str, Any],
    *,
    normal_velocity_m_s: ArrayLike,
    radius_m: ArrayLike,
    radius_b_m: ArrayLike,
    charge_C: ArrayLike | None = None,
    charge_b_C: ArrayLike | None = None,
    mode: str = "mean",
    seed: int = 0,
    out_of_range: str = "clamp",
    flags: bool = False,
    charge_density_C_m2: float | None = None,
) -> dict[str, FloatArray]:
    """Charge exchanged in particle-particle collisions, from a particle-particle table.

    Δq_a = −Δq_b by :func:`pair_charge_transfer` (``pp-condenser``), A_r interpolated by
    :class:`PairTableInterpolator` from ``real_contact_area_m2_mean`` (``mode="mean"``) or
    drawn per collision from ``real_contact_area_m2_quantiles`` (``mode="sample"``: one
    uniform number per collision from ``numpy.random.default_rng(seed)``, piecewise-linear
    inverse CDF between the tabulated levels, as for wall tables).

    Parameters
    ----------
    table_arrays : mapping
        Arrays of a particle-particle table: ``radius_m``, ``radius_b_m``, ``velocity_m_s``,
        ``real_contact_area_m2_mean`` (A, B, V), ``charge_density_C_m2``; for ``"sample"``
        also ``real_contact_area_m2_quantiles`` (A, B, V, Q) and ``quantile_levels``.
    normal_velocity_m_s : array_like
        Normal relative velocity of the two centres (m/s), > 0.
    radius_m, radius_b_m : array_like
        Radii of particles a and b (m), > 0.
    charge_C, charge_b_C : array_like, optional
        Charges of a and b before the collision (C); default uncharged.
    mode, seed, out_of_range, flags
        As for :func:`charge_collisions`.
    charge_density_C_m2 : float, optional
        σ_ab overriding the table's (a stored calibration: the contact mechanics are reused).

    Returns
    -------
    dict of str to ndarray
        ``delta_charge_C`` (of a), ``delta_charge_b_C`` (= −delta_charge_C),
        ``real_contact_area_m2``, ``charge_after_C``, ``charge_b_after_C``.
    """
    if mode not in ("mean", "sample"):
        raise InterpolationInputError("mode", f"must be 'mean' or 'sample', got {mode!r}")
    for key in (*PAIR_AXES, "real_contact_area_m2_mean", "charge_density_C_m2"):
        if key not in table_arrays:
            raise InterpolationInputError("table", f"missing array {key!r}")
    u_in, ra_in, rb_in = np.broadcast_arrays(
        np.asarray(normal_velocity_m_s, dtype=np.float64),
        np.asarray(radius_m, dtype=np.float64),
        np.asarray(radius_b_m, dtype=np.float64),
    )
    shape = u_in.shape
    u, ra, rb = _flat(u_in), _flat(ra_in), _flat(rb_in)
    qa = _flat_charge("charge_C", charge_C, shape)
    qb = _flat_charge("charge_b_C", charge_b_C, shape)
    sigma = (
        float(np.asarray(table_arrays["charge_density_C_m2"], dtype=np.float64).reshape(-1)[0])
        if charge_density_C_m2 is None
        else float(charge_density_C_m2)
    )
    ax_a, ax_b, ax_u = (np.asarray(table_arrays[k], dtype=np.float64) for k in PAIR_AXES)
    flag_arr = np.zeros(u.size, dtype=bool) if flags else None
    if mode == "mean":
        interp = PairTableInterpolator(
            ax_a,
            ax_b,
            ax_u,
            {"A": table_arrays["real_contact_area_m2_mean"]},
            out_of_range=out_of_range,
        )
        base, fr = interp.locate(ra, rb, u, flag_arr)
        area = interp.evaluate("A", base, fr)
    else:
        if "real_contact_area_m2_quantiles" not in table_arrays or "quantile_levels" not in (
            table_arrays
        ):
            raise InterpolationInputError(
                "mode",
                "'sample' needs real_contact_area_m2_quantiles and quantile_levels in the table",
            )
        levels = np.asarray(table_arrays["quantile_levels"], dtype=np.float64).reshape(-1)
        quant = np.asarray(table_arrays["real_contact_area_m2_quantiles"], dtype=np.float64)
        fields = {f"q{k}": quant[..., k] for k in range(levels.size)}
        interp = PairTableInterpolator(ax_a, ax_b, ax_u, fields, out_of_range=out_of_range)
        base, fr = interp.locate(ra, rb, u, flag_arr)
        uniform = np.random.default_rng(seed).random(u.size)
        pos = np.interp(uniform, levels, np.arange(levels.size, dtype=np.float64))
        j = np.minimum(pos.astype(np.intp), levels.size - 2)
        wgt = pos - j
        area = np.empty(u.size)
        for k in range(levels.size - 1):
            sel = j == k
            if sel.any():
                at = base[sel]
                fr_sel = (fr[0][sel], fr[1][sel], fr[2][sel])
                lo = interp.evaluate(f"q{k}", at, fr_sel)
                hi = interp.evaluate(f"q{k + 1}", at, fr_sel)
                area[sel] = lo + wgt[sel] * (hi - lo)
    dq = pair_charge_transfer(area, sigma, qa, ra, qb, rb)
    out = {
        "delta_charge_C": dq.reshape(shape),
        "delta_charge_b_C": (-dq).reshape(shape),
        "real_contact_area_m2": area.reshape(shape),
        "charge_after_C": (qa + dq).reshape(shape),
        "charge_b_after_C": (qb - dq).reshape(shape),
    }
    if flag_arr is not None:
        out["out_of_range"] = flag_arr.reshape(shape)
    return out
