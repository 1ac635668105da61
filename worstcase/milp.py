"""An upper bound on the worst peak-type objective of a loop with limits: the MILP certificate.

Every element of :mod:`controllers.limits` is piecewise linear, so over the horizon the
discrete-time limited loop is a mixed-integer linear program: the split loop's state
recursion ζ[k+1] = A ζ[k] + B (d[k], q[k]) as sparse equality rows (O(samples) variables
per state, no horizon×horizon matrix), each element's clip as three pieces chosen by two
binaries, the set as its own rows (:meth:`JointSet.inequality_form`), and the objective as
a choice of one (sample, sign) by binaries. The objectives are the peak-type ones of
:mod:`worstcase.objectives`, in their maximised sense over t in (t0, horizon], as the linear
engine takes them: the peak max |y|, the nadir depth −min y, the RoCoF max |Δy|/dt.

Big-M constants come from bounds proved before the solve, without a solver:

1. each limited signal is driven, in the loop seen by the MILP, either by its limited value
   (a chain with a pass element: saturation, rate limit, energy limit bound it for any input)
   or by its correction (a chain of dead elements: deadband, backlash bound it); those a
   priori intervals follow from the chain alone;
2. with them and the set's box bounds on the disturbances, every raw signal and the output
   are bounded by the ℓ1 norms of the impulse responses (convolutions over the horizon);
3. these intervals, propagated through each chain, bound every element variable and fix the
   piece wherever the bounds decide it (no binary there).

The falsified point (:func:`worstcase.falsify`) is passed to HiGHS (highspy) as a complete
incumbent (MIP start) and its value as the objective's lower cutoff. The result states
``"worst case"`` only when the proved gap closes to ``gap_target``; otherwise
``"lower bound only"`` with the gap reached.

Where it closes and where it does not: the LP relaxation of a clip whose input ranges far
beyond its band leaves the clipped value almost free inside the band, whatever the formulation
(the convex hull of the graph of clip(x, −0.5, 0.5) over x ∈ [−20, 20] admits v = ±0.476 at
x = 0). The paper's LFC loops with :data:`controllers.DIESEL_LIMITS` are such a case: their
integrators wind up behind the GRC and the output limit, so the raw diesel set-point of a
falsified trajectory itself swings by ±15–33 p.u. against a ±0.5 p.u. band. On the Table 3
test-16 box over 20 s at dt = 0.02 s the root bound is then the a-priori ceiling (Integral
78.47 Hz, DOBC 11.13 Hz) in HiGHS and in SCIP 10 alike (120 s, neither leaves the root node),
and so it stays with the peak's sample and sign fixed, no choice of sample left to relax (root
bound 77.79 and 11.13 Hz, each that sample's own ceiling). The choice of sample is a second weakness, on
short horizons: one binary per (sample, sign) under Σ b = 1 lets the relaxation spread b and
keep t at its ceiling, so on a 2 s horizon (10 periods, 292 binaries) the bound stayed at the
ceiling through 3 434 nodes in 60 s, while the MILP of each single sample closes in 15–20 s.
Measured frontier at dt = 0.02 s: a 1.5 s horizon closes (gap 0.48 %, 7 s Integral, 65 s DOBC),
2 s does not (73 % and 47 % after 120 s); at dt = 0.1 s, 2 s closes and 3 s does not
(``tests/benchmarks/bench_limits.py``, rows ``limits_milp_horizon`` and ``limits_milp_dt``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import highspy
import numpy as np
import scipy.sparse as sp

from controllers import LimitedLoop, simulate_limited
from controllers.limited import correction_name, element_step, raw_name

from .linear import HIGHS_THREADS
from .falsify import Falsification, complete_auxiliaries, falsify
from .objectives import Objective, peak_type_objective
from .peak import worst_case
from .response import to_inputs
from .sets import JointSet

__all__ = ["Certificate", "certify", "CERTIFIED_GAP", "CertificateError", "NO_TIME_LEFT"]

CERTIFIED_GAP = 0.01
"""Relative gap (upper − lower)/upper at or below which the bound is reported as the worst case."""
NO_TIME_LEFT = "Time limit reached before the solve"
"""``Certificate.solver_status`` when building the MILP used the whole time limit (no HiGHS run)."""


class CertificateError(RuntimeError):
    """The MILP cannot be built (an unbounded chain) or contradicts a simulated point."""


@dataclass(frozen=True, slots=True, eq=False)
class Certificate:
    """Bounds on the worst objective of an output of a limited loop over a set.

    Attributes
    ----------
    lower : float
        Simulated objective of a point of the set, in the maximised sense [output unit; RoCoF:
        output unit/s]: peak |y|, nadir depth −min y, or max |Δy|/dt.
    upper : float
        Proved upper bound on that quantity (the MILP's dual bound), same unit.
    gap : float
        (upper − lower) / upper.
    status : str
        ``"worst case"`` when ``gap <= gap_target``, else ``"lower bound only"``.
    solver_status : str
        HiGHS model status (``"Optimal"``, ``"Time limit reached"``...), :data:`NO_TIME_LEFT`, or
        ``"linear"``.
    solve_time : float
        Wall time of the certificate [s] (bounds, build and solve; the falsification not included).
    x : tuple of numpy.ndarray
        The point of the set whose objective is ``lower``.
    t_peak : float
        Time of the sample that attains it [s] (RoCoF: the end of the steepest sample step).
    n_binaries, n_variables, n_rows : int
        Size of the MILP (0 when every limit is inactive).
    warm_start : bool
        Whether the falsified point was passed to HiGHS as an incumbent.
    method : str
        ``"milp"``, or ``"linear"``: every limit inactive, so the linear engine's exact worst
        case (:func:`worstcase.worst_case`) is the certificate.
    objective : str
        The registry name of the objective.
    """

    lower: float
    upper: float
    gap: float
    status: str
    solver_status: str
    solve_time: float
    x: tuple[np.ndarray, ...]
    t_peak: float
    n_binaries: int
    n_variables: int
    n_rows: int
    warm_start: bool
    method: str
    objective: str = "peak"


# --------------------------------------------------------------------------- interval bounds

@dataclass(slots=True)
class _ElementBounds:
    """Per-sample intervals of one element: input x, clip bounds l/u, clip output v, state s, output y."""

    x: tuple[np.ndarray, np.ndarray]
    lo: tuple[np.ndarray, np.ndarray]
    hi: tuple[np.ndarray, np.ndarray]
    v: tuple[np.ndarray, np.ndarray]
    s: tuple[np.ndarray, np.ndarray]
    y: tuple[np.ndarray, np.ndarray]


def _scale(c: float, lo: float, hi: float) -> tuple[float, float]:
    if not c:
        return 0.0, 0.0
    a, b = c * lo, c * hi
    return min(a, b), max(a, b)


def _clip_interval(x: tuple, lo: tuple, hi: tuple) -> tuple[float, float]:
    return min(max(x[0], lo[0]), hi[0]), min(max(x[1], lo[1]), hi[1])


def _chain_bounds(chain, x_lo: np.ndarray, x_hi: np.ndarray) -> tuple[list[_ElementBounds], tuple, tuple]:
    """Interval propagation through one chain: element bounds, chain output y, correction w = y − x."""
    n = x_lo.size
    out = []
    xl, xh = x_lo.copy(), x_hi.copy()
    wl, wh = np.zeros(n), np.zeros(n)
    for f in chain:
        arrays = {k: (np.empty(n), np.empty(n)) for k in ("lo", "hi", "v", "s", "y")}
        s = (0.0, 0.0)
        for k in range(n):
            bs = _scale(f.beta, *s)
            lo_k, hi_k = (f.lower + bs[0], f.lower + bs[1]), (f.upper + bs[0], f.upper + bs[1])
            v = _clip_interval((xl[k], xh[k]), lo_k, hi_k)
            if f.dead:  # y − x = −clip(x − βs, lower, upper)
                xi = (xl[k] - bs[1], xh[k] - bs[0])
                corr = (-min(max(xi[1], f.lower), f.upper), -min(max(xi[0], f.lower), f.upper))
                y = (xl[k] + corr[0], xh[k] + corr[1])
            else:
                y = v
                corr = (-max(xh[k] - hi_k[0], 0.0), max(lo_k[1] - xl[k], 0.0))
            for key, val in (("lo", lo_k), ("hi", hi_k), ("v", v), ("s", s), ("y", y)):
                arrays[key][0][k], arrays[key][1][k] = val
            wl[k] += corr[0]
            wh[k] += corr[1]
            a, b = _scale(f.carry_y, *y), _scale(f.carry_s, *s)
            s = (a[0] + b[0], a[1] + b[1])
        out.append(_ElementBounds((xl.copy(), xh.copy()), *(arrays[k] for k in ("lo", "hi", "v", "s", "y"))))
        xl, xh = arrays["y"]
    return out, (xl, xh), (wl, wh)


@dataclass(slots=True)
class _Mixed:
    """The split loop with each limited signal driven by its a-priori-bounded quantity q."""

    a: np.ndarray
    b: np.ndarray      # [B_d, B_q]
    c: np.ndarray      # rows: raw signals, then the output
    d: np.ndarray
    q_is_y: list[bool]  # q_i = chain output (True) or correction (False)


def _mixed(loop: LimitedLoop, output: str, q_is_y: list[bool]) -> _Mixed:
    """Eliminate w: w_i = y_i − r_i where q_i = y_i, w_i = q_i otherwise (module docstring)."""
    sys = loop.split.system
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    di = [loop.split.inputs.index(i) for i in loop.inputs]
    wi = [loop.split.inputs.index(correction_name(s)) for s in loop.signals]
    rows = [loop.split.outputs.index(raw_name(s)) for s in loop.signals] + [loop.split.outputs.index(output)]
    ns = len(wi)
    py = np.diag(np.array(q_is_y, float)).reshape(ns, ns)
    m = np.eye(ns) + py @ D[np.ix_(rows[:ns], wi)]
    minv = np.linalg.inv(m)  # unit lower triangular in flow order
    k_z = -minv @ py @ C[rows[:ns]]
    k_d = -minv @ py @ D[np.ix_(rows[:ns], di)]
    bw, dw = B[:, wi], D[np.ix_(rows, wi)]
    return _Mixed(A + bw @ k_z, np.hstack([B[:, di] + bw @ k_d, bw @ minv]), C[rows] + dw @ k_z,
                  np.hstack([D[np.ix_(rows, di)] + dw @ k_d, dw @ minv]), q_is_y)


def _impulse(mx: _Mixed, n: int) -> np.ndarray:
    """Markov parameters H[0] = D, H[j] = C A^{j−1} B, shape (n, rows, inputs)."""
    h = np.empty((n,) + mx.d.shape)
    h[0] = mx.d
    p = mx.b
    for j in range(1, n):
        h[j] = mx.c @ p
        p = mx.a @ p
    return h


def _conv_bounds(h: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of Σ_m H[k−m] u[m] for u[m] ∈ [lo, hi] (shape (n, inputs)), per row and sample."""
    n = h.shape[0]
    mid, rad = (lo + hi) / 2.0, (hi - lo) / 2.0
    centre = np.zeros((n, h.shape[1]))
    radius = np.zeros((n, h.shape[1]))
    for o in range(h.shape[1]):
        for c in range(h.shape[2]):
            if np.any(h[:, o, c]):
                centre[:, o] += np.convolve(h[:, o, c], mid[:, c])[:n]
                radius[:, o] += np.convolve(np.abs(h[:, o, c]), rad[:, c])[:n]
    return centre - radius, centre + radius


# --------------------------------------------------------------------------- model assembly

class _Model:
    """A sparse MILP under construction: columns with bounds, rows lo <= A z <= hi."""

    def __init__(self) -> None:
        self.lo: list[np.ndarray] = []
        self.hi: list[np.ndarray] = []
        self.integer: list[np.ndarray] = []
        self.n = 0
        self.entries: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.row_lo: list[float] = []
        self.row_hi: list[float] = []

    def var(self, count: int, lo=-math.inf, hi=math.inf, integer: bool = False) -> np.ndarray:
        idx = np.arange(self.n, self.n + count)
        self.lo.append(np.broadcast_to(np.asarray(lo, float), (count,)).copy())
        self.hi.append(np.broadcast_to(np.asarray(hi, float), (count,)).copy())
        self.integer.append(np.full(count, integer))
        self.n += count
        return idx

    def rows(self, terms: list[tuple[np.ndarray, np.ndarray]], lo, hi) -> None:
        """Rows Σ coef @ z[cols] in [lo, hi]; each term is (cols (q,), coef (m, q))."""
        m = np.atleast_2d(terms[0][1]).shape[0]
        first = len(self.row_lo)
        for cols, coef in terms:
            coef = np.atleast_2d(np.asarray(coef, float)).reshape(m, len(cols))
            r, c = np.nonzero(coef)
            self.entries.append((first + r, np.asarray(cols)[c], coef[r, c]))
        self.row_lo += list(np.broadcast_to(np.asarray(lo, float), (m,)))
        self.row_hi += list(np.broadcast_to(np.asarray(hi, float), (m,)))

    def matrix(self) -> sp.csc_matrix:
        r, c, v = (np.concatenate(x) for x in zip(*self.entries))
        return sp.csc_matrix((v, (r, c)), shape=(len(self.row_lo), self.n))


@dataclass(slots=True)
class _Layout:
    """Column indices of the MILP: set variables, per-sample loop variables, objective."""

    z: np.ndarray
    zeta: np.ndarray   # (n_local, n_states); row 0 unused (ζ = 0 at t0)
    r: np.ndarray      # (n_local, n_signals)
    q: np.ndarray
    out: np.ndarray    # (n_local,)
    elements: list     # per element: dict of index arrays "v", "y", "s", "dl", "dh" (−1: absent)
    t: int
    picks: list        # (local sample, sign, column)


def _d_columns(joint: JointSet, loop: LimitedLoop, n_local: int, names: tuple[str, ...]) -> np.ndarray:
    """z column of each disturbance input at each local sample (−1: input not in the set)."""
    q = round(joint.grid.tau / loop.dt)
    n_p = joint.n_periods
    period = np.minimum(np.arange(n_local) // q, n_p - 1)
    cols = np.full((n_local, len(names)), -1)
    for i, name in enumerate(names):
        if name in joint.names:
            cols[:, i] = joint.names.index(name) * n_p + period
    return cols


def _d_bounds(joint: JointSet, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo_x, hi_x = joint.deviation_bounds()
    lo = np.where(cols >= 0, lo_x[np.maximum(cols, 0)], 0.0)
    hi = np.where(cols >= 0, hi_x[np.maximum(cols, 0)], 0.0)
    return lo, hi


def _d_terms(dcols_j: np.ndarray, coef: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Terms of the disturbance inputs in the set (columns of ``coef`` in input order)."""
    return [(dcols_j[i:i + 1], coef[:, i:i + 1]) for i in range(dcols_j.size) if dcols_j[i] >= 0]


def _recursion_rows(mdl: _Model, mx: _Mixed, lay: _Layout, dcols: np.ndarray, n_s: int) -> None:
    """r, out and ζ⁺ as equalities of ζ, d and q at every local sample."""
    n_d = dcols.shape[1]
    n_local = lay.out.size
    for j in range(n_local):
        for rows, cols_out in ((slice(0, n_s), lay.r[j]), (slice(n_s, n_s + 1), lay.out[j:j + 1])):
            terms = [(cols_out, np.eye(len(cols_out))), (lay.q[j], -mx.d[rows, n_d:])]
            terms += _d_terms(dcols[j], -mx.d[rows, :n_d])
            if j:
                terms.append((lay.zeta[j], -mx.c[rows]))
            mdl.rows(terms, 0.0, 0.0)
        if j + 1 < n_local:
            terms = [(lay.zeta[j + 1], np.eye(mx.a.shape[0])), (lay.q[j], -mx.b[:, n_d:])]
            terms += _d_terms(dcols[j], -mx.b[:, :n_d])
            if j:
                terms.append((lay.zeta[j], -mx.a))
            mdl.rows(terms, 0.0, 0.0)


def _element_vars(mdl: _Model, f, eb: _ElementBounds, n_local: int) -> dict:
    """Columns of one element: v, y, s (stateful) and the binaries where the piece is open."""
    cols = {"v": mdl.var(n_local, eb.v[0], eb.v[1]), "y": mdl.var(n_local, eb.y[0], eb.y[1])}
    cols["s"] = mdl.var(n_local, eb.s[0], eb.s[1]) if f.stateful else None
    x_lo, x_hi = eb.x
    can_lo = x_lo < eb.lo[1]
    can_hi = x_hi > eb.hi[0]
    cols["dl"] = np.where(can_lo, 0, -1)
    cols["dh"] = np.where(can_hi, 0, -1)
    for key, can in (("dl", can_lo), ("dh", can_hi)):
        k = np.flatnonzero(can)
        cols[key][k] = mdl.var(k.size, 0.0, 1.0, integer=True)
    return cols


def _element_rows(mdl: _Model, f, eb: _ElementBounds, cols: dict, x_cols: np.ndarray) -> None:
    """v = clip(x, L + βs, U + βs) by pieces; y; s⁺ (module docstring of :mod:`controllers.limits`)."""
    n_local = x_cols.size
    for j in range(n_local):
        v, y, x = cols["v"][j], cols["y"][j], x_cols[j]
        s = cols["s"][j] if cols["s"] is not None and j else None
        bs = [([s], [[-f.beta]])] if s is not None else []
        dl, dh = cols["dl"][j], cols["dh"][j]
        m1, m2 = eb.v[1][j] - eb.x[0][j], eb.x[1][j] - eb.v[0][j]
        m3, m4 = eb.v[1][j] - eb.lo[0][j], eb.hi[1][j] - eb.v[0][j]
        if math.isfinite(f.lower):
            mdl.rows([([v], [[1.0]])] + bs, f.lower, math.inf)
        if math.isfinite(f.upper):
            mdl.rows([([v], [[1.0]])] + bs, -math.inf, f.upper)
        # v − x <= M1·δl and x − v <= M2·δh (v = x on the pass piece)
        mdl.rows([([v, x], [[1.0, -1.0]])] + ([([dl], [[-m1]])] if dl >= 0 else []), -math.inf, 0.0)
        mdl.rows([([x, v], [[1.0, -1.0]])] + ([([dh], [[-m2]])] if dh >= 0 else []), -math.inf, 0.0)
        if dl >= 0:  # on the lower piece v = L + βs
            mdl.rows([([v, dl], [[1.0, m3]])] + bs, -math.inf, f.lower + m3)
        if dh >= 0:
            mdl.rows([([v, dh], [[-1.0, m4]])] + [([s], [[f.beta]])] * (s is not None), -math.inf, m4 - f.upper)
        if dl >= 0 and dh >= 0:
            mdl.rows([([dl, dh], [[1.0, 1.0]])], -math.inf, 1.0)
        if f.dead:
            mdl.rows([([y, x, v], [[1.0, -1.0, 1.0]])] + bs, 0.0, 0.0)
        else:
            mdl.rows([([y, v], [[1.0, -1.0]])], 0.0, 0.0)
        if cols["s"] is not None and j + 1 < n_local:
            terms = [([cols["s"][j + 1], y], [[1.0, -f.carry_y]])]
            if s is not None:
                terms.append(([s], [[-f.carry_s]]))
            mdl.rows(terms, 0.0, 0.0)


@dataclass(slots=True)
class _Built:
    model: _Model
    layout: _Layout
    mixed: _Mixed
    dcols: np.ndarray
    forms: tuple
    lead: int
    n_binaries: int


def _series_terms(obj: Objective, out: np.ndarray, j: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Columns and coefficients of the objective's series at local sample j: y[j], or (y[j] − y[j−1])/dt."""
    if obj.derivative:
        return out[[j, j - 1]], np.array([1.0, -1.0]) / dt
    return out[j:j + 1], np.ones(1)


def _objective_rows(mdl: _Model, obj: Objective, out: np.ndarray, h_out: np.ndarray, u_lo: np.ndarray,
                    u_hi: np.ndarray, lower: float, dt: float) -> tuple[int, list]:
    """The objective variable t = max over (sample, sign) of sign·series, by one binary per pick.

    The series' bounds come from the output's Markov parameters (differenced for a derivative
    objective, so a RoCoF bound is not the difference of two peak bounds); a (sample, sign)
    whose bound stays below ``lower`` cannot be the maximiser and gets no binary.
    """
    first = 2 if obj.derivative else 1  # the linear engine's convention: samples after t0, diffs among them
    if obj.derivative:
        h_out = np.diff(h_out, axis=0, prepend=0.0) / dt
    s_lo, s_hi = (b[:, 0] for b in _conv_bounds(h_out, u_lo, u_hi))
    # (sample, sign, upper, lower bound of sign·series)
    cand = [(j, sgn) + ((s_hi[j], s_lo[j]) if sgn > 0 else (-s_lo[j], -s_hi[j]))
            for j in range(first, out.size) for sgn in obj.signs]
    t_hi = max(c[2] for c in cand)
    t = int(mdl.var(1, lower, max(t_hi, lower))[0])
    picks = []
    for j, sgn, ub, lb in cand:
        if ub >= lower:
            b = int(mdl.var(1, 0.0, 1.0, integer=True)[0])
            big = t_hi - lb
            cols, coef = _series_terms(obj, out, j, dt)
            mdl.rows([([t, b], [[1.0, big]]), (cols, -sgn * coef[None, :])], -math.inf, big)
            picks.append((j, sgn, b))
    if not picks:
        raise CertificateError("certify: no sample can reach the lower bound (the bounds are inconsistent)")
    mdl.rows([(np.array([b for _, _, b in picks]), np.ones((1, len(picks))))], 1.0, 1.0)
    return t, picks


def _build(loop: LimitedLoop, joint: JointSet, output: str, obj: Objective, lower: float) -> _Built:
    """Bounds (module docstring, steps 1–3) and the MILP over the local samples t0, t0 + dt, …"""
    forms = tuple(tuple(f for f in chain if not f.inactive) for chain in loop.forms())
    n = int(round(joint.grid.horizon / loop.dt)) + 1
    lead = round(joint.grid.t0 / joint.grid.tau) * round(joint.grid.tau / loop.dt)
    n_local = n - lead
    free = np.full(n_local, math.inf)
    q_lo, q_hi, q_is_y = [], [], []
    for i, chain in enumerate(forms):
        _, y, w = _chain_bounds(chain, -free, free)
        use_y = bool(np.all(np.isfinite(y[0]) & np.isfinite(y[1])))
        bound = y if use_y else w
        if not np.all(np.isfinite(bound[0]) & np.isfinite(bound[1])):
            raise CertificateError(f"certify: the limits on signal={loop.signals[i]!r} bound neither its value nor "
                                   "its correction, so no big-M exists")
        q_is_y.append(use_y)
        q_lo.append(bound[0])
        q_hi.append(bound[1])
    mx = _mixed(loop, output, q_is_y)
    dcols = _d_columns(joint, loop, n_local, loop.inputs)
    d_lo, d_hi = _d_bounds(joint, dcols)
    h = _impulse(mx, n_local)
    inputs_lo = np.hstack([d_lo, np.array(q_lo).T.reshape(n_local, -1)])
    inputs_hi = np.hstack([d_hi, np.array(q_hi).T.reshape(n_local, -1)])
    lo, hi = _conv_bounds(h, inputs_lo, inputs_hi)
    n_s = len(forms)
    mdl = _Model()
    form = joint.inequality_form()
    z = mdl.var(form.n_z, form.lo, form.hi)
    if form.G.shape[0]:
        g = form.G.tocoo()
        mdl.entries.append((g.row + len(mdl.row_lo), z[g.col], g.data))
        mdl.row_lo += [-math.inf] * form.G.shape[0]
        mdl.row_hi += list(form.h)
    n_x = mx.a.shape[0]
    zeta = mdl.var(n_local * n_x).reshape(n_local, n_x)
    r = mdl.var(n_local * n_s, lo[:, :n_s].ravel(), hi[:, :n_s].ravel()).reshape(n_local, n_s)
    q = mdl.var(n_local * n_s, np.array(q_lo).T.ravel(), np.array(q_hi).T.ravel()).reshape(n_local, n_s)
    out = mdl.var(n_local, lo[:, n_s], hi[:, n_s])
    elements = []
    for i, chain in enumerate(forms):
        ebs, _, _ = _chain_bounds(chain, lo[:, i], hi[:, i])
        x_cols = r[:, i]
        for f, eb in zip(chain, ebs):
            cols = _element_vars(mdl, f, eb, n_local)
            _element_rows(mdl, f, eb, cols, x_cols)
            elements.append(cols)
            x_cols = cols["y"]
        for j in range(n_local):
            terms = [([q[j, i]], [[1.0]]), ([x_cols[j]], [[-1.0]])]
            if not mx.q_is_y[i]:
                terms.append(([r[j, i]], [[1.0]]))
            mdl.rows(terms, 0.0, 0.0)
    t, picks = _objective_rows(mdl, obj, out, h[:, n_s:], inputs_lo, inputs_hi, lower, loop.dt)
    _recursion_rows(mdl, mx, _Layout(z, zeta, r, q, out, elements, t, picks), dcols, n_s)
    n_bin = int(sum(i.sum() for i in mdl.integer))
    return _Built(mdl, _Layout(z, zeta, r, q, out, elements, t, picks), mx, dcols, forms, lead, n_bin)


# --------------------------------------------------------------------------- incumbent

def _incumbent(built: _Built, obj: Objective, dt: float, z_set: np.ndarray, value: float) -> np.ndarray:
    """Every MILP column for one point of the set, by the MILP's own recursion.

    Raises
    ------
    CertificateError
        When the recursion's objective differs from the simulator's (the model would be wrong).
    """
    lay, mx, mdl = built.layout, built.mixed, built.model
    val = np.zeros(mdl.n)
    val[lay.z] = z_set
    n_local, n_s = lay.out.size, len(built.forms)
    n_d = built.dcols.shape[1]
    d = np.where(built.dcols >= 0, z_set[np.maximum(built.dcols, 0)], 0.0)
    zeta = np.zeros(mx.a.shape[0])
    states = [0.0] * len(lay.elements)
    outs = np.zeros(n_local)
    for j in range(n_local):
        base = mx.c @ zeta + mx.d[:, :n_d] @ d[j]
        q_j = np.zeros(n_s)
        e = 0
        for i, chain in enumerate(built.forms):
            r_i = base[i] + mx.d[i, n_d:n_d + i] @ q_j[:i]
            x = r_i
            for f in chain:
                cols = lay.elements[e]
                if cols["s"] is not None:
                    val[cols["s"][j]] = states[e]
                lo = f.lower + f.beta * states[e]
                hi = f.upper + f.beta * states[e]
                val[cols["v"][j]] = min(max(x, lo), hi)
                x, states[e], mode = element_step(f, x, states[e])
                val[cols["y"][j]] = x
                if cols["dl"][j] >= 0:
                    val[cols["dl"][j]] = float(mode == -1)
                if cols["dh"][j] >= 0:
                    val[cols["dh"][j]] = float(mode == 1)
                e += 1
            q_j[i] = x if mx.q_is_y[i] else x - r_i
            val[lay.r[j, i]] = r_i
        val[lay.q[j]] = q_j
        outs[j] = mx.c[n_s] @ zeta + mx.d[n_s] @ np.concatenate([d[j], q_j])
        val[lay.out[j]] = outs[j]
        if j:
            val[lay.zeta[j]] = zeta
        zeta = mx.a @ zeta + mx.b @ np.concatenate([d[j], q_j])
    first = 2 if obj.derivative else 1
    series = np.diff(outs, prepend=0.0) / dt if obj.derivative else outs
    best, k, sgn_k = max((sgn * series[j], j, sgn) for j in range(first, n_local) for sgn in obj.signs)
    if abs(best - value) > 1e-6 * max(1.0, abs(value)):
        raise CertificateError(f"certify: MILP recursion {obj.name}={best!r} != simulated {obj.name}={value!r}")
    val[lay.t] = best
    for j, sgn, b in lay.picks:
        val[b] = float(j == k and sgn == sgn_k)
    return val


# --------------------------------------------------------------------------- solve

def _interrupt_at(h: highspy.Highs, deadline: float) -> None:
    """Stop ``h`` at the wall-clock ``deadline`` (perf_counter), which HiGHS's own time limit
    overran in the root node (measured, DOBC loop, 120 s limit: 134 s at dt = 0.1 s, 128 s at
    0.05 s; 120.2 and 122.3 s with this). An interrupted MIP keeps its valid dual bound. The
    repair LP of a MIP start that misses the 1e-9 tolerances runs outside both clocks."""
    def stop(event) -> None:
        if time.perf_counter() > deadline:
            event.interrupt()

    for hook in (h.cbSimplexInterrupt, h.cbIpmInterrupt, h.cbMipInterrupt):
        hook.subscribe(stop)


def _solve(built: _Built, time_limit: float, gap_target: float, start: np.ndarray | None, seed: int):
    mdl = built.model
    a = mdl.matrix()
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = mdl.n, a.shape[0]
    cost = np.zeros(mdl.n)
    cost[built.layout.t] = 1.0
    lp.col_cost_ = cost
    lp.col_lower_, lp.col_upper_ = np.concatenate(mdl.lo), np.concatenate(mdl.hi)
    lp.row_lower_, lp.row_upper_ = np.array(mdl.row_lo), np.array(mdl.row_hi)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = a.indptr, a.indices, a.data
    lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = mdl.n, a.shape[0]
    integer = np.concatenate(mdl.integer)
    lp.integrality_ = [highspy.HighsVarType.kInteger if i else highspy.HighsVarType.kContinuous for i in integer]
    lp.sense_ = highspy.ObjSense.kMaximize
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.passModel(lp)
    for key, value in (("time_limit", float(time_limit)), ("mip_rel_gap", float(gap_target) / 2.0),
                       ("random_seed", int(seed)), ("threads", HIGHS_THREADS), ("mip_feasibility_tolerance", 1e-9),
                       ("primal_feasibility_tolerance", 1e-9)):
        h.setOptionValue(key, value)
    warm = False
    if start is not None:
        sol = highspy.HighsSolution()
        sol.col_value = list(start)
        sol.value_valid = True
        warm = h.setSolution(sol) == highspy.HighsStatus.kOk
    _interrupt_at(h, time.perf_counter() + time_limit)
    h.run()
    info = h.getInfo()
    model_status = h.getModelStatus()
    # the interrupt is this module's own wall-clock time limit
    status = h.modelStatusToString(highspy.HighsModelStatus.kTimeLimit if model_status ==
                                   highspy.HighsModelStatus.kInterrupt else model_status)
    x = np.array(h.getSolution().col_value) if info.primal_solution_status else None
    return status, float(info.mip_dual_bound), x, warm


def _evaluate(loop: LimitedLoop, joint: JointSet, output: str, obj: Objective, z: np.ndarray) -> tuple[float, float]:
    """(objective in the maximised sense, time of its sample [s]) of the point ``z`` of the set,
    simulated over t in (t0, horizon] as the linear engine reduces it."""
    y = simulate_limited(loop, to_inputs(joint, z), joint.grid.horizon, (output,))[output][0]
    k0 = round(joint.grid.t0 / loop.dt)
    value, k = obj.reduce(y[k0 + 1:], loop.dt)
    return float(value), (k0 + 1 + k + int(obj.derivative)) * loop.dt


def certify(loop: LimitedLoop, joint: JointSet, output: str = "df", *, objective: str = "peak",
            incumbent: Falsification | None = None, time_limit: float = 120.0, gap_target: float = CERTIFIED_GAP,
            seed: int = 0) -> Certificate:
    """Bounds on the worst objective of ``output`` of a limited loop over ``joint``: lower, proved upper, gap.

    Parameters
    ----------
    loop : LimitedLoop
        The loop with its limits.
    joint : JointSet
        The uncertainty set (its grid sets the horizon).
    output : str
        The output whose objective is bounded.
    objective : str
        A peak-type objective of :mod:`worstcase.objectives`: ``"peak"`` (max |y|), ``"nadir"``
        (bounded as the depth −min y) or ``"rocof"`` (max |Δy|/dt).
    incumbent : Falsification, optional
        A point of the set to start from (default: :func:`worstcase.falsify` of ``objective`` with
        its defaults and ``seed``). Its objective is re-simulated here, so the falsified point
        of any objective serves.
    time_limit : float
        Wall-time budget of the certificate [s] (> 0): bounds, build and the HiGHS solve, which
        gets what is left (the falsification of a default incumbent is not counted).
    gap_target : float
        Relative gap at which the result is the worst case (default :data:`CERTIFIED_GAP`).
    seed : int
        HiGHS random seed (and the falsification's).

    Returns
    -------
    Certificate
        ``lower`` and ``upper`` bound the objective in its maximised sense; ``status`` is
        ``"worst case"`` only when ``gap <= gap_target``. With every limit inactive the loop is
        linear and the certificate is the linear engine's exact worst case.

    Raises
    ------
    ObjectiveNotSupportedError
        An energy objective (ISE, IAE) or another objective that is not peak-type.
    """
    obj = peak_type_objective(objective, "certify")
    if not (math.isfinite(time_limit) and time_limit > 0):
        raise ValueError(f"certify: time_limit={time_limit!r} must be > 0 [s]")
    if not 0 < gap_target < 1:
        raise ValueError(f"certify: gap_target={gap_target!r} must lie in (0, 1)")
    t0 = time.perf_counter()
    if loop.inactive:
        wc = worst_case(loop.linear, joint, obj.name, output)
        value, bound = obj.sign * wc.value, obj.sign * wc.bound
        gap = (bound - value) / bound if bound else 0.0
        return Certificate(value, bound, gap, "worst case" if gap <= gap_target else "lower bound only", "linear",
                           time.perf_counter() - t0, wc.x, wc.t_peak, 0, 0, 0, False, "linear", obj.name)
    fal = falsify(loop, joint, output, objective=obj.name, seed=seed) if incumbent is None else incumbent
    t0 = time.perf_counter()
    z_fal = joint.stack(fal.x)
    lower, t_peak = _evaluate(loop, joint, output, obj, z_fal)
    best_x = fal.x
    built = _build(loop, joint, output, obj, lower)
    z_set = complete_auxiliaries(joint.inequality_form(), z_fal)
    start = _incumbent(built, obj, loop.dt, z_set, lower)
    left = time_limit - (time.perf_counter() - t0)
    status, upper, x, warm = (_solve(built, left, gap_target, start, seed) if left > 0
                              else (NO_TIME_LEFT, math.nan, None, False))
    if x is not None:
        cand = joint.split(np.clip(x[built.layout.z][: joint.size], *joint.deviation_bounds()))
        if joint.contains(joint.stack(cand)):
            value, t_cand = _evaluate(loop, joint, output, obj, joint.stack(cand))
            if value > lower:
                lower, best_x, t_peak = value, tuple(np.array(p) for p in cand), t_cand
    if status != "Optimal" and not (math.isfinite(upper) and upper >= lower):
        # HiGHS stopped (e.g. at its time limit, before its root relaxation) without a dual bound: the proved
        # a-priori ceiling of the objective variable (from the linear analysis) is the bound.
        upper = float(np.concatenate(built.model.hi)[built.layout.t])
    if upper < lower - 1e-6 * max(1.0, abs(lower)):
        raise CertificateError(f"certify: proved bound upper={upper!r} < simulated lower={lower!r} (status={status})")
    upper = max(upper, lower)
    gap = (upper - lower) / abs(upper) if upper else 0.0
    mdl = built.model
    return Certificate(lower, upper, gap, "worst case" if gap <= gap_target else "lower bound only", status,
                       time.perf_counter() - t0, best_x, t_peak, built.n_binaries, mdl.n, len(mdl.row_lo), warm,
                       "milp", obj.name)
