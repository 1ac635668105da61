"""Grid models from the power-system simulator ANDES: a linearisation and its nonlinear replay.

ANDES (https://github.com/CURENT/andes, GPL-3.0) is an optional install (``pip install
'wc-dobc[andes]'``); this module is user-side code loaded as a user model
(``model = "examples.andes_grid:linearised"``) and is never imported by the MIT packages.

Signals
-------
Every signal is a deviation from the power-flow operating point.

* inputs ``dP_<load>`` [p.u. on the system base]: active power of a load (positive = more
  load); ``dP_<generator>`` [p.u.]: extra active power of a static generator (PV, slack),
  applied as a negative load at its bus (positive = more generation).
* outputs ``df_<machine>`` [Hz]: speed deviation of a synchronous machine, (ω − 1)·f_n;
  ``df_coi`` [Hz]: the centre of inertia, Σ M_i ω_i / Σ M_i (M on the system base);
  ``dP_<line>`` [p.u.]: active power entering the line at its ``bus1`` end.

Names are ``<model>_<idx>`` (``dP_PQ_0``, ``df_GENROU_1``, ``dP_Line_4``) unless the ANDES idx
already starts with its model name. :func:`signal_units` gives the unit of any name.

Use
---
:func:`linearised` (the user model), :func:`replay` (its nonlinear replay, same keyword
arguments); for many replays of one case, :func:`operating_point` once, then
:func:`linearise` and :func:`simulate`; :func:`held` samples a worst case's inputs for them.
docs/andes.md has the measurements.

Linearisation (method)
----------------------
ANDES writes the grid as T·ẋ = f(x, y, p), 0 = g(x, y, p), with T = diag(``dae.Tf``) and
some T_i = 0. At the operating point the loads are held at constant power (``PQ`` with
``p2p = q2q = 1``) and the load powers p enter only the bus active-power balance,
∂g/∂p = +1 at the load's bus (the ``PQ`` equation ``a = … + p2p·Ppf``). The linear
descriptor system E·ż = J·z + B·p, y = C·z with z = (x, y), E = diag(T, 0) and
J = [[fx, fy], [gx, gy]] (ANDES's own Jacobians) is reduced to a state-space model by
spectral separation of the pencil (J, E): with M = (J − σE)⁻¹E (σ = :data:`PENCIL_SHIFT`),
the finite eigenvalues λ of the pencil are those of M with μ = 1/(λ − σ) ≠ 0 (|λ − σ| below
:data:`FASTEST_MODE`). A sorted real Schur form and a Sylvester equation split M into its
finite part M₁ and its nilpotent part, giving A = σI + M₁⁻¹ exactly on the finite modes and
a feedthrough D from the nilpotent part (line flows jump with a load step). This handles the
zero time constants and the higher-index constraints of the IEEE 39-bus case (IEEEST
stabiliser filters with zero time constants), which ANDES 2.0's own ``EIG`` routine turns
into spurious modes near +1 1/s (docs/andes.md has the numbers and the TDS check).

The zero angle mode (all rotor and bus angles shifted together) is an exact eigenvalue 0 of
A that no output sees (speeds and line flows depend on angle differences only): it is
removed exactly by an orthogonal change of coordinates that splits it off (A v₀ = 0 and
C v₀ = 0 make the remaining states independent of it), not by a tolerance-based
``control.minreal`` that could also drop weakly coupled modes.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import control as ct
import numpy as np
import scipy.linalg as sla

__all__ = ["CASES", "PENCIL_SHIFT", "FASTEST_MODE", "ZERO_MODE_TOL", "STABILITY_MARGIN", "GY_PIVOT_RTOL",
           "ROUNDOFF_RTOL", "TDS_TOL", "AndesUnavailableError", "AndesCaseError", "UnstableCaseError", "ReplayError",
           "OperatingPoint", "operating_point", "linearised", "linearise", "descriptor", "line_flow", "replay",
           "simulate", "held", "signal_units"]

CASES = ("kundur/kundur_full.xlsx", "ieee39/ieee39_full.xlsx")
"""Bundled ANDES cases this adapter is tested on (any case ANDES's ``get_case`` finds, or a file, is accepted)."""
PENCIL_SHIFT = 1.0
"""Shift σ [1/s] of the pencil inversion (J − σE)⁻¹E: any real number that is not a mode of a stable grid."""
FASTEST_MODE = 1e6
"""|λ − σ| [rad/s] beyond which a mode of the pencil counts as infinite (algebraic); measured: the fastest finite
mode of Kundur and IEEE 39 is ~150 rad/s and the infinite ones are exact zeros of M, a gap of > 1e15."""
ZERO_MODE_TOL = 1e-8
"""|λ| [rad/s] below which a mode is the angle reference's exact zero (measured: 1e-13 on Kundur and IEEE 39)."""
STABILITY_MARGIN = 1e-6
"""Largest real part [1/s] a linearised mode may have; a case with a mode beyond it is refused."""
GY_PIVOT_RTOL = 1e-12
"""Smallest LU pivot of gy, relative to the largest, for which the algebraic variables are eliminated directly
(exact and ~(1 + m/n)³ times cheaper); below it the whole descriptor goes to the pencil separation."""
ROUNDOFF_RTOL = 1e-6
"""Relative size [-] below which a coupling counts as round-off: an output's view of the zero mode, an improper term."""
TDS_TOL = 1e-8
"""Newton tolerance of the replayed TDS [p.u.]: ANDES's default 1e-4 is of the order of a 1 % load step's response."""

_CONSTANT_POWER = {"p2p": 1.0, "p2i": 0.0, "p2z": 0.0, "q2q": 1.0, "q2i": 0.0, "q2z": 0.0, "pq2z": 0}
_NEGATIVE_LOAD = "neg_"


class AndesUnavailableError(ImportError, ValueError):
    """ANDES is not installed (it is the optional ``andes`` extra).

    Also a ``ValueError``: the campaigns' model loader turns a model function's ``ValueError``
    into a one-line spec error (exit 2), which is what a user without ANDES should see.
    """


class AndesCaseError(ValueError):
    """An ANDES case that cannot be used: unknown file, unknown device, power flow that does not solve."""


class ReplayError(RuntimeError):
    """ANDES TDS did not reach the end of the replayed trajectory (the nonlinear grid did not survive it)."""


class UnstableCaseError(AndesCaseError):
    """The linearised grid has a mode in the right half-plane (no finite worst case)."""


def _andes():
    try:
        import andes
    except ImportError:
        raise AndesUnavailableError("ANDES is not installed: pip install 'wc-dobc[andes]' (or: pip install andes)"
                                    ) from None
    andes.config_logger(stream_level=40)
    return andes


def _label(model: str, idx) -> str:
    s = str(idx)
    return s if s.startswith(model) else f"{model}_{s}"


def signal_units(name: str) -> str:
    """Unit of an adapter signal: ``"Hz"`` for ``df_*``, ``"p.u."`` for ``dP_*`` (system base)."""
    if name.startswith("df_"):
        return "Hz"
    if name.startswith("dP_"):
        return "p.u."
    raise ValueError(f"signal_units: name={name!r} is not an andes_grid signal (df_* or dP_*)")


def _case_path(case: str) -> str:
    if Path(case).is_file():
        return str(case)
    path = _andes().get_case(case, check=False)
    if not Path(path).is_file():
        raise AndesCaseError(f"case={case!r} is neither a file nor a bundled ANDES case (e.g. {CASES[0]!r})")
    return str(path)


def _static_gen_bus(ss, gen):
    for name in ("PV", "Slack"):
        mdl = ss.models[name]
        if gen in mdl.idx.v:
            return name, mdl.bus.v[mdl.idx.v.index(gen)]
    raise AndesCaseError(f"generators_as_loads: {gen!r} is not a static generator (PV or Slack) of the case")


@dataclass(frozen=True, slots=True, eq=False)
class OperatingPoint:
    """An ANDES system at its power flow, initialised for TDS, with the channels as constant-power loads.

    Attributes
    ----------
    system : andes.System
        The loaded system (mutated by :func:`replay`).
    channels : tuple of str
        Input names, in order.
    loads : tuple
        The ANDES ``PQ`` idx driven by each channel.
    signs : numpy.ndarray
        +1 for a load channel, −1 for a generator channel (a negative load).
    base : numpy.ndarray
        Power-flow active power of each driven load [p.u.] (0 for a generator channel).
    x0, y0 : numpy.ndarray
        States and algebraic variables at the operating point (after TDS initialisation).
    setup_time, pflow_time : float
        Wall time of loading and of the power flow + TDS initialisation [s].
    """

    system: object
    channels: tuple[str, ...]
    loads: tuple
    signs: np.ndarray
    base: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    setup_time: float
    pflow_time: float


def operating_point(case: str, loads="all", generators_as_loads=()) -> OperatingPoint:
    """Load ``case``, make the loads constant power, solve the power flow and initialise TDS.

    Parameters
    ----------
    case : str
        A bundled case (``"kundur/kundur_full.xlsx"``) or a file ANDES reads.
    loads : "all" or sequence
        ``PQ`` idx of the load channels.
    generators_as_loads : sequence
        Static generator idx (PV, Slack) whose extra output is a channel, as a negative load.

    Raises
    ------
    AndesCaseError
        Unknown case, load or generator, or a power flow that does not converge.
    """
    if isinstance(loads, str) and loads != "all":
        raise AndesCaseError(f"loads={loads!r} must be 'all' or a list of PQ idx")
    andes = _andes()
    path = _case_path(case)
    t0 = time.perf_counter()
    ss = andes.load(path, default_config=True, no_output=True, setup=False)
    all_loads = list(ss.PQ.idx.v)
    chosen = all_loads if isinstance(loads, str) else list(loads)
    if not chosen and not generators_as_loads:
        raise AndesCaseError("loads and generators_as_loads are both empty: the model would have no input")
    if len(set(map(str, chosen))) != len(chosen):
        raise AndesCaseError(f"loads={list(chosen)!r} name a load twice")
    for ld in chosen:
        if ld not in all_loads:
            raise AndesCaseError(f"loads: {ld!r} is not a PQ load of {case!r}; the loads are {all_loads}")
    gens = list(generators_as_loads)
    for gen in gens:
        model, bus = _static_gen_bus(ss, gen)
        ss.add("PQ", {"idx": f"{_NEGATIVE_LOAD}{_label(model, gen)}", "bus": bus, "p0": 0.0, "q0": 0.0,
                      "Vn": ss.Bus.Vn.v[ss.Bus.idx.v.index(bus)]})
    for key, value in _CONSTANT_POWER.items():
        setattr(ss.PQ.config, key, value)
    ss.setup()
    # No timed events: the case's own disturbances (Kundur trips a line at 2 s) are not ours, and their
    # switching times would insert 1e-4 s steps that move TDS off the sample grid.
    ss.options["flat"] = True
    t1 = time.perf_counter()
    ss.PFlow.run()
    if not ss.PFlow.converged:
        raise AndesCaseError(f"case={case!r}: the power flow does not converge")
    ss.TDS.config.no_tqdm = 1
    ss.TDS.init()
    if not ss.TDS.initialized:
        raise AndesCaseError(f"case={case!r}: TDS initialisation failed")
    channels = tuple(f"dP_{_label('PQ', ld)}" for ld in chosen)
    channels += tuple(f"dP_{_label(_static_gen_bus(ss, g)[0], g)}" for g in gens)
    driven = tuple(chosen) + tuple(f"{_NEGATIVE_LOAD}{_label(_static_gen_bus(ss, g)[0], g)}" for g in gens)
    signs = np.r_[np.ones(len(chosen)), -np.ones(len(gens))]
    base = ss.PQ.Ppf.v[[ss.PQ.idx.v.index(ld) for ld in driven]].copy()
    x0, y0 = np.array(ss.dae.x, dtype=float), np.array(ss.dae.y, dtype=float)
    return OperatingPoint(ss, channels, driven, signs, base, x0, y0, t1 - t0, time.perf_counter() - t1)


# --- outputs -----------------------------------------------------------------------------------------------

def _machines(ss):
    return [ss.models[m] for m in ss.groups["SynGen"].models if ss.models[m].n]


def line_flow(line, y, grad: bool = False):
    """Active power into each line at its bus1 end [p.u.]: ANDES's own ``Line.a1`` equation.

    Parameters
    ----------
    line : andes Line model
        ``system.Line`` after setup.
    y : numpy.ndarray
        Algebraic variables, shape (..., m) (one or many time steps).
    grad : bool
        Also return the gradient: a dict from the line's variables (``v1``, ``a1``, ``v2``,
        ``a2``) to ∂P/∂variable per line [p.u./p.u., p.u./rad].
    """
    v1, a1, v2, a2 = (y[..., var.a] for var in (line.v1, line.a1, line.v2, line.a2))
    g, b = line.ghk.v, line.bhk.v
    ue, it, it2 = line.ue.v, line.itap.v, line.itap2.v
    d = a1 - a2 - line.phi.v
    p = ue * (v1 ** 2 * (line.gh.v + g) * it2 - v1 * v2 * (g * np.cos(d) + b * np.sin(d)) * it)
    if not grad:
        return p
    dd = ue * v1 * v2 * (g * np.sin(d) - b * np.cos(d)) * it
    dv1 = ue * (2 * v1 * (line.gh.v + g) * it2 - v2 * (g * np.cos(d) + b * np.sin(d)) * it)
    dv2 = -ue * v1 * (g * np.cos(d) + b * np.sin(d)) * it
    return p, {line.v1: dv1, line.a1: dd, line.v2: dv2, line.a2: -dd}


def _output_table(ss, outputs):
    """The output names asked for ("speeds" expanded), the machine and line tables, and f_n [Hz]."""
    fn = float(ss.config.freq)
    machines = {f"df_{_label(m.class_name, i)}": (m, k) for m in _machines(ss) for k, i in enumerate(m.idx.v)}
    lines = {f"dP_{_label('Line', i)}": k for k, i in enumerate(ss.Line.idx.v)}
    names = []
    for token in outputs:
        if token == "speeds":
            names += list(machines)
        elif token == "df_coi" or token in machines or token in lines:
            names.append(token)
        else:
            raise AndesCaseError(f"outputs: {token!r} is not 'speeds', 'df_coi', a machine "
                                 f"({list(machines)[:3]}...) or a line ({list(lines)[:3]}...)")
    if len(set(names)) != len(names):
        raise AndesCaseError(f"outputs={list(outputs)!r} name a signal twice")
    if not names:
        raise AndesCaseError("outputs must name at least one signal")
    return names, machines, lines, fn


# --- linearisation -----------------------------------------------------------------------------------------

def _dense(mat) -> np.ndarray:
    import kvxopt  # ANDES's sparse matrices (installed with ANDES)

    return np.array(kvxopt.matrix(mat))


def descriptor(op: OperatingPoint, outputs):
    """The linear DAE E ż = J z + B p, y = C z at the operating point, z = (x, y) (dense).

    Returns E, J (ANDES's Jacobians [[fx, fy], [gx, gy]]), B (load channels), C (outputs)
    and the output names. C (sE − J)⁻¹ B is the transfer function :func:`linearise` realises.
    """
    ss = op.system
    dae = ss.dae
    n = dae.n
    J = np.block([[_dense(dae.fx), _dense(dae.fy)], [_dense(dae.gx), _dense(dae.gy)]])
    E = np.zeros_like(J)
    E[:n, :n] = np.diag(dae.Tf)
    B = np.zeros((J.shape[0], len(op.channels)))
    for j, ld in enumerate(op.loads):
        k = ss.PQ.idx.v.index(ld)
        B[n + ss.PQ.a.a[k], j] = op.signs[j] * ss.PQ.ue.v[k]
    names, C = _output_matrix(ss, outputs, J.shape[0])
    return E, J, B, C, names


def _output_matrix(ss, outputs, size: int):
    names, machines, lines, fn = _output_table(ss, outputs)
    n = ss.dae.n
    C = np.zeros((len(names), size))
    _, grads = line_flow(ss.Line, np.asarray(ss.dae.y), grad=True)
    total_m = sum(float(np.sum(mm.M.v)) for mm in _machines(ss))
    for r, name in enumerate(names):
        if name == "df_coi":
            for mm in _machines(ss):
                C[r, mm.omega.a] += fn * mm.M.v / total_m
        elif name in machines:
            mm, k = machines[name]
            C[r, mm.omega.a[k]] = fn
        else:
            k = lines[name]
            for var, g in grads.items():
                C[r, n + var.a[k]] += g[k]
    return names, C


def _eliminate_algebraic(E, J, B, C, n: int):
    """Exact Schur complement on the algebraic variables y when gy is non-singular (size n + m → n).

    Returns E, J, B, C on the states alone and the feedthrough D₀ = −C_y gy⁻¹ g_p; a singular
    gy leaves the descriptor as it is (D₀ = 0) for the pencil separation to handle.
    """
    gy = J[n:, n:]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sla.LinAlgWarning)  # judged below, on the pivots
        lu = sla.lu_factor(gy, check_finite=False)
    pivots = np.abs(np.diag(lu[0]))
    if not np.all(np.isfinite(lu[0])) or np.min(pivots) <= GY_PIVOT_RTOL * np.max(pivots):
        return E, J, B, C, np.zeros((C.shape[0], B.shape[1]))
    X = sla.lu_solve(lu, np.hstack([J[n:, :n], B[n:]]))
    gx_, gp_ = X[:, :n], X[:, n:]
    fy, cy = J[:n, n:], C[:, n:]
    return (E[:n, :n], J[:n, :n] - fy @ gx_, B[:n] - fy @ gp_, C[:, :n] - cy @ gx_, -cy @ gp_)


def _finite_part(E, J, B, C, sigma: float = PENCIL_SHIFT, fastest: float = FASTEST_MODE):
    """Exact state-space form (A, B, C, D) of the finite modes of E ż = J z + B p, y = C z, and their basis."""
    shifted = J - sigma * E
    lu = sla.lu_factor(shifted, check_finite=False)
    if not np.all(np.isfinite(lu[0])) or np.min(np.abs(np.diag(lu[0]))) == 0.0:
        raise AndesCaseError(f"J - sigma*E is singular at sigma={sigma!r}: the pencil has a mode there")
    M = sla.lu_solve(lu, E)
    Bt = sla.lu_solve(lu, B)
    thr = 1.0 / fastest  # μ = 1/(λ − σ) [s]
    T, Z, k = sla.schur(M, output="real", sort=lambda re, im: math.hypot(re, im) > thr)
    T11, T12, T22 = T[:k, :k], T[:k, k:], T[k:, k:]
    X = sla.solve_sylvester(T11, -T22, -T12)
    V1 = Z[:, :k]
    W1t = (Z[:, :k].T - X @ Z[:, k:].T)
    V2 = Z[:, :k] @ X + Z[:, k:]
    W2t = Z[:, k:].T
    iT11 = np.linalg.inv(T11)
    A = sigma * np.eye(k) + iT11
    Bm = iT11 @ (W1t @ Bt)
    Cm = C @ V1
    P = W2t @ Bt
    D = -C @ V2 @ P
    _check_proper(C @ V2, T22, P, max(np.max(np.abs(D)), np.max(np.abs(Cm @ Bm)), 1e-300))
    return A, Bm, Cm, D, V1


def _check_proper(CV2, T22, P, scale: float) -> None:
    """The nilpotent part adds −Σ_j CV2·T22ʲ·P·(s − σ)ʲ: only j = 0 (the feedthrough) may be non-zero."""
    for j in range(1, T22.shape[0] + 1):
        P = T22 @ P
        if not np.any(P):
            return
        term = float(np.max(np.abs(CV2 @ P), initial=0.0))
        if term > ROUNDOFF_RTOL * scale:
            raise AndesCaseError(f"the outputs respond to derivative {j} of the load power (term {term:.3g}): "
                                 "choose other outputs")


def _remove_zero_mode(A, B, C, names, tol: float = ZERO_MODE_TOL):
    lam, vecs = np.linalg.eig(A)
    zero = np.flatnonzero(np.abs(lam) < tol)
    if zero.size == 0:
        return A, B, C
    if zero.size > 1:
        raise AndesCaseError(f"{zero.size} modes within {tol} rad/s of zero (only the angle reference is expected): "
                             f"{np.sort_complex(lam[zero])}")
    v0 = np.real(vecs[:, zero[0]])
    v0 /= np.linalg.norm(v0)
    seen = np.abs(C @ v0)
    if np.max(seen, initial=0.0) > ROUNDOFF_RTOL * max(np.max(np.abs(C)), 1e-300):
        worst = names[int(np.argmax(seen))]
        raise AndesCaseError(f"output {worst!r} sees the zero angle mode (|C v0|={np.max(seen):.3g}): it "
                             "depends on an absolute angle")
    # An orthogonal Q whose first column is ±v0: in ξ = Qᵀx the first state feeds nothing (A v0 = 0, C v0 = 0).
    Q = np.linalg.svd(v0[:, None], full_matrices=True)[0]
    At = Q.T @ A @ Q
    return At[1:, 1:], (Q.T @ B)[1:], (C @ Q)[:, 1:]


def _refuse_unstable(op: OperatingPoint, A, V1, case: str, margin: float) -> None:
    lam, vecs = np.linalg.eig(A)
    # The angle reference's zero is judged on its own: split off exactly, or refused if an output sees it.
    bad = np.flatnonzero((lam.real > margin) & (np.abs(lam) >= ZERO_MODE_TOL))
    if bad.size == 0:
        return
    x_names = list(op.system.dae.x_name)
    n = len(x_names)
    named = []
    for i in bad[np.argsort(-lam.real[bad])][:3]:
        z = np.abs((V1 @ vecs[:, i])[:n])
        named.append(f"{lam[i]:.4g} ({x_names[int(np.argmax(z))]})")
    raise UnstableCaseError(f"case={case!r} has {bad.size} mode(s) with real part > {margin}: " + ", ".join(named))


def linearised(case: str = CASES[0], loads="all", generators_as_loads=(), outputs=("df_coi", "speeds")
               ) -> ct.StateSpace:
    """Linearised grid around its power flow: load powers [p.u.] → speeds, COI frequency [Hz], line flows [p.u.].

    Parameters
    ----------
    case : str
        Bundled ANDES case (see :data:`CASES`) or a case file.
    loads : "all" or sequence
        ``PQ`` idx of the load channels (inputs ``dP_<load>``, positive = more load) [p.u.].
    generators_as_loads : sequence
        Static generator idx (PV, Slack) whose extra output is a channel ``dP_<gen>`` [p.u.],
        positive = more generation (a negative load at the generator's bus).
    outputs : sequence of str
        ``"df_coi"``, ``"speeds"`` (every machine), ``"df_<machine>"``, ``"dP_<line>"``.

    Returns
    -------
    control.StateSpace
        Continuous, with named inputs and outputs (units: :func:`signal_units`); the zero
        angle mode removed.

    Raises
    ------
    AndesUnavailableError
        ANDES is not installed.
    AndesCaseError
        Unknown case, device or output, or a power flow that does not solve.
    UnstableCaseError
        A mode with real part above :data:`STABILITY_MARGIN` (:func:`linearise` takes another),
        named with the state that dominates it.
    """
    op = operating_point(case, loads, generators_as_loads)
    return linearise(op, outputs, case=case)


def linearise(op: OperatingPoint, outputs=("df_coi", "speeds"), *, case: str = "", margin: float = STABILITY_MARGIN,
              keep_zero_mode: bool = False) -> ct.StateSpace:
    """:func:`linearised` at an :class:`OperatingPoint` already solved (``keep_zero_mode`` for checks)."""
    E, J, B, C, names = descriptor(op, outputs)
    E, J, B, C, D0 = _eliminate_algebraic(E, J, B, C, op.system.dae.n)
    A, Bm, Cm, D, V1 = _finite_part(E, J, B, C)
    D = D + D0
    _refuse_unstable(op, A, V1, case or "case", margin)
    if not keep_zero_mode:
        A, Bm, Cm = _remove_zero_mode(A, Bm, Cm, names)
    return ct.ss(A, Bm, Cm, D, inputs=list(op.channels), outputs=names, name=f"andes_{Path(case).stem or 'case'}")


# --- replay in ANDES TDS -----------------------------------------------------------------------------------

def _grid(t) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or t[0] < 0:
        raise ValueError(f"replay: t (shape {t.shape}) must be at least 2 finite sample times >= 0 [s]")
    dt = np.diff(t)
    if not (dt[0] > 0 and np.allclose(dt, dt[0], rtol=1e-9, atol=0)):
        raise ValueError(f"replay: t must be equally spaced and increasing (steps {dt.min():.6g}..{dt.max():.6g} s)")
    return t


def _input_matrix(op: OperatingPoint, t: np.ndarray, trajectories) -> np.ndarray:
    U = np.zeros((len(op.channels), t.size))
    for name, values in trajectories.items():
        if name not in op.channels:
            raise ValueError(f"replay: trajectory {name!r} is not a channel; the channels are {list(op.channels)}")
        v = np.asarray(values, dtype=float)
        if v.shape != t.shape or not np.all(np.isfinite(v)):
            raise ValueError(f"replay: trajectories[{name!r}] shape {v.shape} must be finite and match t {t.shape}")
        U[op.channels.index(name)] = v
    return U


def _outputs_of(op: OperatingPoint, names, X: np.ndarray, Y: np.ndarray) -> dict[str, np.ndarray]:
    ss = op.system
    _, machines, lines, fn = _output_table(ss, names)
    total_m = sum(float(np.sum(m.M.v)) for m in _machines(ss))
    flows = line_flow(ss.Line, Y) if any(n in lines for n in names) else None
    out = {}
    for name in names:
        if name == "df_coi":
            y = sum(X[:, m.omega.a] @ m.M.v for m in _machines(ss)) / total_m * fn
        elif name in machines:
            m, k = machines[name]
            y = X[:, m.omega.a[k]] * fn
        else:
            y = flows[:, lines[name]]
        out[name] = y - y[0]
    return out


def simulate(op: OperatingPoint, t, trajectories, outputs=("df_coi", "speeds"), tol: float = TDS_TOL
             ) -> dict[str, np.ndarray]:
    """Replay load trajectories in ANDES TDS at an :class:`OperatingPoint` (see :func:`replay`)."""
    t = _grid(t)
    U = _input_matrix(op, t, trajectories)
    names = _output_table(op.system, outputs)[0]
    ss = op.system
    if ss.dae.t > 0:
        ss.TDS.reinit()
    rows = [ss.PQ.idx.v.index(ld) for ld in op.loads]
    dt = float(t[1] - t[0])

    def hold(now, system):
        # ANDES calls this with the end time of the step about to be taken, (now - dt, now]: hold the
        # input of the sample interval that step lies in (zero-order hold, as the linear loop).
        k = int(np.searchsorted(t, now - 0.5 * dt, side="right")) - 1
        system.PQ.Ppf.v[rows] = op.base + op.signs * (U[:, k] if k >= 0 else 0.0)

    ss.TDS.config.tstep = dt
    # Half a step past the last sample: with tf on it, rounding can leave a last step of ~1e-15 s that ANDES
    # rejects ("time step reduced to zero").
    ss.TDS.config.tf = float(t[-1]) + 0.5 * dt
    ss.TDS.config.tol = tol
    ss.TDS.config.limit_store = 0  # keep the whole history in memory: it is read back below
    ss.TDS.callpert = hold
    try:
        ss.TDS.run(no_summary=True)
    finally:
        ss.TDS.callpert = None
    if ss.TDS.busted or ss.dae.t < t[-1]:
        v_min = float(np.min(np.asarray(ss.dae.y)[ss.Bus.v.a]))
        raise ReplayError(f"replay: ANDES TDS stopped at t={float(ss.dae.t):.4g} s before t={t[-1]:.4g} s "
                          f"(Newton diverged; lowest bus voltage v_min={v_min:.3f} p.u.: a voltage collapse "
                          "of the constant-power loads if well below 1)")
    tt, X, Y = _history(op)
    # On the grid the weights are exactly 0 or 1; where ANDES halved a step to converge (fixed step with
    # shrinking), its later steps lie off the grid and the samples are interpolated linearly between them.
    idx = np.clip(np.searchsorted(tt, t, side="left"), 1, tt.size - 1)
    w = np.clip((t - tt[idx - 1]) / (tt[idx] - tt[idx - 1]), 0.0, 1.0)[:, None]
    Xs, Ys = (1 - w) * X[idx - 1] + w * X[idx], (1 - w) * Y[idx - 1] + w * Y[idx]
    # Row 0 is the operating point at t = 0: the reference the deviations are taken from.
    out = _outputs_of(op, names, np.vstack([X[:1], Xs]), np.vstack([Y[:1], Ys]))
    return {name: y[1:] for name, y in out.items()}


def _history(op: OperatingPoint):
    """TDS history (t, x, y) with the operating point as its first row (ANDES stores from the first step on)."""
    ts = op.system.dae.ts
    tt, X, Y = np.asarray(ts.t, dtype=float), np.asarray(ts.x), np.asarray(ts.y)
    if tt.size == 0 or tt[0] > 0:
        tt, X, Y = np.r_[0.0, tt], np.vstack([op.x0, X]), np.vstack([op.y0, Y])
    keep = np.r_[True, np.diff(tt) > 0]
    return tt[keep], X[keep], Y[keep]


def replay(t, trajectories, *, case: str = CASES[0], loads="all", generators_as_loads=(),
           outputs=("df_coi", "speeds"), tol: float = TDS_TOL) -> dict[str, np.ndarray]:
    """Worst-case load trajectories replayed in ANDES's nonlinear time-domain simulation (TDS).

    The keyword arguments other than ``tol`` are exactly those of :func:`linearised`, so the
    same ``[plant.parameters]`` serve both: ``replay(t=t, trajectories=x, **parameters)``.
    The operating point is cached per (case, loads, generators); a replay resets it first.

    Parameters
    ----------
    t : array_like
        Equally spaced sample times [s], t[0] >= 0; also the TDS step (fixed step, implicit trapezoid).
    trajectories : mapping of str to array_like
        Channel name (``dP_<load>``) → deviation [p.u.] at each t, held until the next sample
        (zero-order hold, as the linear loop sees it); 0 before t[0]; a channel left out is 0.
    case, loads, generators_as_loads, outputs :
        As :func:`linearised`.
    tol : float
        Newton tolerance of TDS [p.u.].

    Returns
    -------
    dict of str to numpy.ndarray
        Output name → deviation from the operating point at each t [Hz or p.u.], the same
        names as :func:`linearised`. The loads stay constant power throughout.

    Raises
    ------
    ValueError
        A bad t, an unknown channel, a trajectory of the wrong shape.
    AndesCaseError
        As :func:`linearised`.
    ReplayError
        TDS stopped before the end (e.g. a voltage collapse).
    """
    key = loads if isinstance(loads, str) else tuple(loads)
    return simulate(_cached_point(case, key, tuple(generators_as_loads)), t, trajectories, outputs, tol)


@lru_cache(maxsize=4)
def _cached_point(case: str, loads, generators_as_loads: tuple) -> OperatingPoint:
    return operating_point(case, loads, generators_as_loads)


def held(inputs, t) -> dict[str, np.ndarray]:
    """Piecewise-constant inputs (``WorstCase.inputs``: name → ``PiecewiseConstant``) sampled at t [s].

    Value k of a ``PiecewiseConstant`` holds on [k·period, (k+1)·period) and the last one to
    the end; the samples are ready for :func:`replay` (and equal the ZOH input of the linear loop).
    """
    t = _grid(t)
    out = {}
    for name, pc in inputs.items():
        values = np.asarray(pc.values, dtype=float)
        values = values[0] if values.ndim == 2 else values
        k = np.minimum(np.floor(t / pc.period + 1e-9).astype(int), values.size - 1)
        out[name] = values[k]
    return out
