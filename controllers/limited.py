"""Loops with limit elements, and their exact discrete-time simulation.

A :class:`LimitedLoop` is the linear loop (the one the linear engine analyses) plus its
*split* form: the same loop with every limitable signal ``s`` tapped, so that the loop sees
``s = s_raw + w_s``. The split loop has the extra inputs ``w_<s>`` (the correction a limit
adds) and the extra outputs ``<s>_raw`` (the signal before the limit). With the limits
``φ``, the limited loop is the linear loop driven by the disturbances plus the split loop
driven by ``w[k] = φ(s_raw[k]) − s_raw[k]``, applied at every sample and held over it.

By superposition the disturbance part is :func:`controllers.simulate` itself (lifted and
batched), and only the correction is a per-sample recursion; with every limit inactive the
correction is exactly zero and the result is the linear simulator's, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import control as ct
import numpy as np

from plants import APPENDIX_A_LFC, LFCParameters

from .dobc import DOBC
from .limits import ClipForm, LimitElement, LimitError
from .loops import DEFAULT_DT, IDEAL_DERIVATIVE_N, ClosedLoop, close_loop, lfc_loop
from .pid import PID, Integral
from .simulate import Response, SimulationError, simulate

__all__ = ["LimitedLoop", "LimitedResponse", "LFC_LIMIT_SIGNALS", "tap_signals", "lfc_limited_loop",
           "simulate_limited", "raw_name", "correction_name", "correction", "sample_gradient", "lfc_blocks",
           "limited_loop",
           "element_step"]

LFC_LIMIT_SIGNALS = ("df_gov", "u", "u_gov", "x_gov", "dP_DG")
"""Limitable signals of :func:`lfc_limited_loop`: the frequency the droop sees [Hz], the
controller's set-point, the governor input (set-point − droop), the governor output (valve
position) and the diesel output [p.u.]."""


def raw_name(signal: str) -> str:
    """Output name of ``signal`` before its limits in a split loop."""
    return f"{signal}_raw"


def correction_name(signal: str) -> str:
    """Input name of the correction added to ``signal`` in a split loop."""
    return f"w_{signal}"


@dataclass(frozen=True, slots=True, eq=False)
class LimitedLoop:
    """A linear loop with limit elements on some of its signals.

    Parameters
    ----------
    linear : ClosedLoop
        The loop without limits (its inputs and outputs are the limited loop's).
    split : ClosedLoop
        The same loop, tapped: inputs ``linear.inputs`` + ``w_<s>``, outputs ``linear.outputs``
        + ``<s>_raw`` for every limitable signal ``s``; same ``dt``.
    limits : tuple of LimitElement
        The elements, applied per signal in the given order.

    Raises
    ------
    LimitError
        A limit on a signal the split loop does not tap, an element that is no LimitElement,
        or an algebraic loop between limited signals.
    """

    linear: ClosedLoop
    split: ClosedLoop
    limits: tuple[LimitElement, ...] = ()
    signals: tuple[str, ...] = field(init=False)
    _d_raw_w: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "limits", tuple(self.limits))
        if abs(self.split.dt - self.linear.dt) > 1e-12 * self.linear.dt:
            raise LimitError(f"LimitedLoop: split dt={self.split.dt!r} != linear dt={self.linear.dt!r}")
        missing = [i for i in self.linear.inputs if i not in self.split.inputs]
        if missing:
            raise LimitError(f"LimitedLoop: split loop lacks the inputs {missing}")
        tapped = self.tapped
        for el in self.limits:
            if not isinstance(el, LimitElement):
                raise LimitError(f"LimitedLoop: limit={el!r} is no LimitElement")
            if el.signal not in tapped:
                raise LimitError(f"limit {el.kind}: signal={el.signal!r} is not a limitable signal of "
                                 f"{self.linear.name!r}; limitable: {list(tapped)}")
        order, d = self._flow_order(list(dict.fromkeys(el.signal for el in self.limits)))
        object.__setattr__(self, "signals", order)
        object.__setattr__(self, "_d_raw_w", d)

    @property
    def tapped(self) -> tuple[str, ...]:
        """Every signal a limit may act on."""
        ins = set(self.split.inputs)
        return tuple(o[:-4] for o in self.split.outputs if o.endswith("_raw") and correction_name(o[:-4]) in ins)

    @property
    def dt(self) -> float:
        return self.linear.dt

    @property
    def inputs(self) -> tuple[str, ...]:
        return self.linear.inputs

    @property
    def outputs(self) -> tuple[str, ...]:
        return self.linear.outputs

    @property
    def name(self) -> str:
        return self.linear.name + "".join(f" {el.kind}({el.signal})" for el in self.limits)

    def with_limits(self, limits: Sequence[LimitElement]) -> LimitedLoop:
        """The same loop with other limits."""
        return LimitedLoop(self.linear, self.split, tuple(limits))

    def chain(self, signal: str) -> tuple[LimitElement, ...]:
        """The elements on ``signal``, in application order."""
        return tuple(el for el in self.limits if el.signal == signal)

    def forms(self) -> tuple[tuple[ClipForm, ...], ...]:
        """The clip forms of each signal's chain (order of :attr:`signals`) at this loop's dt."""
        return tuple(tuple(el.clip_form(self.dt) for el in self.chain(s)) for s in self.signals)

    @property
    def inactive(self) -> bool:
        """True when every element is the identity (the loop is its linear part)."""
        return all(f.inactive for chain in self.forms() for f in chain)

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B_w, C_raw, D_raw,w) of the split loop for the limited signals (order of :attr:`signals`)."""
        sys = self.split.system
        wi = [self.split.inputs.index(correction_name(s)) for s in self.signals]
        ri = [self.split.outputs.index(raw_name(s)) for s in self.signals]
        return (np.asarray(sys.A, float), np.asarray(sys.B, float)[:, wi], np.asarray(sys.C, float)[ri],
                self._d_raw_w)

    def _flow_order(self, signals: list[str]) -> tuple[tuple[str, ...], np.ndarray]:
        """The signals ordered so that each raw value depends directly only on earlier corrections."""
        sys = self.split.system
        d_all = np.asarray(sys.D, float)

        def feed(a: str, b: str) -> float:  # ∂ a_raw / ∂ w_b at the same sample
            return d_all[self.split.outputs.index(raw_name(a)), self.split.inputs.index(correction_name(b))]

        order: list[str] = []
        rest = list(signals)
        while rest:
            ready = [s for s in rest if all(feed(s, o) == 0.0 for o in rest)]
            if not ready:
                raise LimitError(f"LimitedLoop: limited signals {rest} feed each other without delay (algebraic loop)")
            order += ready
            rest = [s for s in rest if s not in ready]
        d = np.array([[feed(a, b) for b in order] for a in order]).reshape(len(order), len(order))
        return tuple(order), d


@dataclass(frozen=True, slots=True, eq=False)
class LimitedResponse:
    """A batched response of a limited loop.

    Attributes
    ----------
    response : Response
        Outputs of the limited loop (``response["df"]``...).
    raw : dict[str, numpy.ndarray]
        Each limited signal before its limits, (batch, n_samples).
    limited : dict[str, numpy.ndarray]
        Each limited signal after its limits, (batch, n_samples).
    modes : tuple of numpy.ndarray
        Per element (order of :attr:`LimitedLoop.signals` then chain): −1 at the lower bound
        of its clip, +1 at the upper, 0 inside; shape (n_samples, batch), int8.
    """

    response: Response
    raw: dict[str, np.ndarray]
    limited: dict[str, np.ndarray]
    modes: tuple[np.ndarray, ...]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.response[name]

    @property
    def t(self) -> np.ndarray:
        return self.response.t

    def active(self, signal: str) -> np.ndarray:
        """Where the limits on ``signal`` change it, (batch, n_samples) bool."""
        return self.limited[signal] != self.raw[signal]


def simulate_limited(loop: LimitedLoop, inputs: Mapping[str, object], horizon: float,
                     outputs: tuple[str, ...] | None = None) -> LimitedResponse:
    """Simulate a batch of scenarios through a limited loop from rest (exact per sample).

    Parameters
    ----------
    loop : LimitedLoop
        The loop and its limits.
    inputs, horizon, outputs
        As for :func:`controllers.simulate`.

    Returns
    -------
    LimitedResponse
        With every limit inactive, ``response`` equals ``simulate(loop.linear, ...)`` bit for bit.
    """
    outs = tuple(loop.outputs) if outputs is None else tuple(outputs)
    lin = simulate(loop.linear, inputs, horizon, outs)
    n = lin.t.size
    batch = lin.batch
    if not loop.signals:
        return LimitedResponse(lin, {}, {}, ())
    raw_lin = simulate(loop.split, inputs, horizon, tuple(raw_name(s) for s in loop.signals))
    base = np.stack([np.broadcast_to(raw_lin[raw_name(s)], (batch, n)) for s in loop.signals])
    w, raw, modes = correction(loop, base)
    out = lin.outputs
    if np.any(w):
        corr = simulate(loop.split, {correction_name(s): w[i] for i, s in enumerate(loop.signals)}, horizon, outs)
        out = {o: lin.outputs[o] + corr.outputs[o] for o in outs}
    response = Response(lin.t, out, lin.inputs)
    return LimitedResponse(response, {s: raw[i] for i, s in enumerate(loop.signals)},
                           {s: raw[i] + w[i] for i, s in enumerate(loop.signals)}, modes)


def _first_nonzero(base: np.ndarray) -> int:
    nz = np.flatnonzero(np.any(base != 0, axis=(0, 1)))
    return int(nz[0]) if nz.size else base.shape[2]


def correction(loop: LimitedLoop, base: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, ...]]:
    """The per-sample recursion of the limits.

    Parameters
    ----------
    loop : LimitedLoop
        The loop.
    base : numpy.ndarray
        Raw limited signals of the disturbance part alone, (n_signals, batch, n_samples).

    Returns
    -------
    w, raw : numpy.ndarray
        Corrections and raw signals, (n_signals, batch, n_samples): limited = raw + w.
    modes : tuple of numpy.ndarray
        As :attr:`LimitedResponse.modes`.
    """
    a, bw, cr, dr = loop.matrices()
    forms = loop.forms()
    n_sig, batch, n = base.shape
    modes = tuple(np.zeros((n, batch), np.int8) for chain in forms for _ in chain)
    index, e = [], 0
    for chain in forms:  # (element index, form) of the elements that act
        index.append([(e + j, f) for j, f in enumerate(chain) if not f.inactive])
        e += len(chain)
    feeds = [bool(i) and bool(dr[i, :i].any()) for i in range(n_sig)]
    # Before the first non-zero raw sample every element maps 0 to 0 from its zero state.
    first = _first_nonzero(base)
    if batch == 1:
        w, raw = _recursion_one(a, bw, cr, dr, index, feeds, base[:, 0, :], modes, first)
        return w[:, None, :], raw[:, None, :], modes
    w = np.zeros_like(base)
    raw = base.copy()
    states = [np.zeros(batch) for chain in forms for _ in chain]
    z = np.zeros((a.shape[0], batch))
    for k in range(first, n):
        r_k = base[:, :, k] + cr @ z
        for i, chain in enumerate(index):
            r = r_k[i] + (dr[i, :i] @ w[:i, :, k]) if feeds[i] else r_k[i]
            x = r
            for e, f in chain:
                x, states[e], modes[e][k] = _apply(f, x, states[e], _clip_batch)
            raw[i, :, k] = r
            w[i, :, k] = x - r
        z = a @ z + bw @ w[:, :, k]
    return w, raw, modes


def _recursion_one(a, bw, cr, dr, index, feeds, base, modes, first) -> tuple[np.ndarray, np.ndarray]:
    """:func:`correction` for one scenario on Python floats: numpy's per-call overhead would
    dominate the few flops of a sample. Returns w and raw, (n_signals, n_samples)."""
    n_sig, n = base.shape
    n_x = a.shape[0]
    stacked = np.vstack([cr, a])  # one product gives the raw signals' state part and A z
    w_all, raw_all = np.zeros((n, n_sig)), base.T.copy()
    base_t = base.T.tolist()
    states = [0.0] * len(modes)
    z = np.zeros(n_x)
    dr_rows = dr.tolist()
    for k in range(first, n):
        sz = stacked @ z
        r_state = sz[:n_sig].tolist()
        w_k = [0.0] * n_sig
        b_k = base_t[k]
        for i, chain in enumerate(index):
            r = b_k[i] + r_state[i]
            if feeds[i]:
                r += sum(dr_rows[i][j] * w_k[j] for j in range(i))
            x = r
            for e, f in chain:
                x, states[e], modes[e][k] = _apply(f, x, states[e], _clip_scalar)
            raw_all[k, i] = r
            w_k[i] = x - r
        if any(w_k):
            w_all[k] = w_k
            z = sz[n_sig:] + bw @ w_all[k]
        else:
            z = sz[n_sig:]
    return w_all.T.copy(), raw_all.T.copy()


def _clip_scalar(x: float, lo: float, hi: float) -> tuple[float, int]:
    if x < lo:
        return lo, -1
    if x > hi:
        return hi, 1
    return x, 0


def _clip_batch(x: np.ndarray, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    return np.minimum(np.maximum(x, lo), hi), np.where(x < lo, -1, np.where(x > hi, 1, 0))


def element_step(f: ClipForm, x: float, s: float) -> tuple[float, float, int]:
    """One active element at one sample on floats: (output, next state, piece −1/0/+1)."""
    return _apply(f, x, s, _clip_scalar)


def _apply(f: ClipForm, x, s, clip):
    """One element at one sample: (output, next state, active piece)."""
    lo, hi = (f.lower + f.beta * s, f.upper + f.beta * s) if f.beta else (f.lower, f.upper)
    v, mode = clip(x, lo, hi)
    y = (x - v + f.beta * s if f.beta else x - v) if f.dead else v
    s_next = f.carry_y * y + f.carry_s * s if (f.carry_y or f.carry_s) else s
    return y, s_next, mode


def sample_gradient(loop: LimitedLoop, result: LimitedResponse, output: str, k: int, scenario: int = 0,
                    first: int = 0) -> np.ndarray:
    """Gradient of ``output[k]`` with respect to every disturbance sample, on the active pieces.

    With the pieces of ``result`` fixed the limited loop is linear time-varying; one backward
    (adjoint) pass through it gives the whole gradient, without a pulse-response matrix.

    Parameters
    ----------
    loop : LimitedLoop
        The loop that produced ``result``.
    result : LimitedResponse
        A response with its element modes.
    output : str
        The output, e.g. ``"df"``.
    k : int
        The sample of ``output``.
    scenario : int
        The batch row of ``result``.
    first : int
        Earliest sample whose gradient is wanted (earlier columns stay zero).

    Returns
    -------
    numpy.ndarray
        Shape (n_inputs, n_samples): ∂ output[k] / ∂ input[j] per sample, in ``loop.inputs`` order.
    """
    if output not in loop.outputs:
        raise SimulationError(f"output={output!r} not in loop outputs {list(loop.outputs)}")
    sys = loop.split.system
    a, bw, cr, dr = loop.matrices()
    di = [loop.split.inputs.index(i) for i in loop.inputs]
    oi = loop.split.outputs.index(output)
    ri = [loop.split.outputs.index(raw_name(s)) for s in loop.signals]
    b, c, d = (np.asarray(m, float) for m in (sys.B, sys.C, sys.D))
    bd, c_out, d_out_d, d_out_w = b[:, di], c[oi], d[oi, di], d[oi][[loop.split.inputs.index(correction_name(s))
                                                                      for s in loop.signals]]
    d_raw_d = d[np.ix_(ri, di)]
    forms = loop.forms()
    n = result.t.size
    n_x, n_s = a.shape[0], len(forms)
    stacked = np.vstack([a.T, bw.T, bd.T])  # one product gives Aᵀλ, B_wᵀλ and B_dᵀλ
    raw_back = np.hstack([cr, d_raw_d]).T  # (n_x + n_d, n_s): the raw signals' adjoint into λ and ∂/∂d
    dr_rows = dr.tolist()
    # Per element and sample, the slopes of its active piece, as Python floats.
    chains, e = [], 0
    for chain in forms:
        entries = []
        for q, f in enumerate(chain):
            if not f.inactive:
                passes = (result.modes[e + q][:, scenario] == 0) != f.dead
                entries.append((f.carry_y, f.carry_s, e + q, passes.astype(float).tolist(),
                                np.where(passes, 0.0, f.beta).tolist()))
        chains.append(entries[::-1])
        e += len(chain)
    grad = np.zeros((len(di), n))
    lam_z = np.zeros(n_x)
    lam_s = [0.0] * e
    for j in range(k, first - 1, -1):
        v = stacked @ lam_z
        g_w = v[n_x:n_x + n_s].tolist()
        if j == k:
            v[:n_x] += c_out
            v[n_x + n_s:] += d_out_d
            g_w = [g + x for g, x in zip(g_w, d_out_w.tolist())]
        r_bars = [0.0] * n_s
        for i in range(n_s - 1, -1, -1):
            x_bar = g_w[i]  # adjoint of the chain output y_i; w_i = y_i − r_i
            for carry_y, carry_s, el, slope, shift in chains[i]:
                x_bar += carry_y * lam_s[el]
                lam_s[el] = shift[j] * x_bar + carry_s * lam_s[el]
                x_bar *= slope[j]
            r_bar = x_bar - g_w[i]
            r_bars[i] = r_bar
            for jj in range(i):
                g_w[jj] += dr_rows[i][jj] * r_bar
        back = raw_back @ np.array(r_bars) if n_s else np.zeros(n_x + len(di))
        lam_z = v[:n_x] + back[:n_x]
        grad[:, j] = v[n_x + n_s:] + back[n_x:]
    return grad


# --------------------------------------------------------------------------- building split loops

def tap_signals(blocks: Sequence[ct.StateSpace], signals: Sequence[str]) -> list[ct.StateSpace]:
    """Blocks of a diagram with each of ``signals`` cut open: ``s = s_raw + w_s``.

    The block that produces ``s`` now produces ``s_raw``; a junction adds the correction input
    ``w_s``, so every consumer of ``s`` (and the loop's output ``s``) sees the corrected value.

    Raises
    ------
    LimitError
        A signal that no block produces, or that two blocks produce.
    """
    out = list(blocks)
    for s in signals:
        producers = [i for i, b in enumerate(out) if s in b.output_labels]
        if len(producers) != 1:
            raise LimitError(f"tap_signals: signal={s!r} is produced by {len(producers)} blocks, needs exactly one")
        b = out[producers[0]]
        labels = [raw_name(s) if o == s else o for o in b.output_labels]
        out[producers[0]] = ct.ss(b.A, b.B, b.C, b.D, inputs=list(b.input_labels), outputs=labels, name=b.name)
        out.append(ct.summing_junction([raw_name(s), correction_name(s)], s, name=f"tap_{s}"))
    return out


def _lag(T: float, inp: str, out: str, gain: float = 1.0) -> ct.StateSpace:
    return ct.ss(ct.tf([gain], [T, 1.0]), inputs=[inp], outputs=[out], name=f"blk_{out}")


def _static(k: float, inp: str, out: str) -> ct.StateSpace:
    return ct.ss([], [], [], [[k]], inputs=[inp], outputs=[out], name=f"blk_{out}")


def _base_tf(base: Integral | PID) -> ct.TransferFunction:
    if isinstance(base, PID) and not base.is_proper:
        base = PID(base.K_p, base.K_i, base.K_d, N=IDEAL_DERIVATIVE_N)
    if not isinstance(base, (Integral, PID)):
        raise LimitError(f"base controller={base!r} must be Integral or PID")
    return base.tf()


def lfc_blocks(p: LFCParameters, base: Integral | PID, dobc: DOBC | None,
               extra_power: Sequence[str] = ()) -> list[ct.StateSpace]:
    """The LFC loop of :func:`controllers.lfc_loop` as a diagram of single-signal blocks.

    Every signal of :data:`LFC_LIMIT_SIGNALS` is produced by exactly one block, so that
    :func:`tap_signals` can cut it; the cut measurement is ``m``/``y`` as in ``lfc_loop``.
    ``extra_power`` names further power injections [p.u.] added at the power balance (a
    battery's, produced by blocks the caller adds).
    """
    blocks = [
        _lag(p.T_g, "u_gov", "x_gov"), _lag(p.T_d, "x_gov", "dP_DG"),
        _lag(p.T_vsc, "dP_pv", "x_vsc"), _lag(p.T_lc, "x_vsc", "dP_pv_inj"),
        _lag(p.T_p, "dP_net", "df", gain=p.K_p),
        ct.summing_junction(["dP_DG", "dP_pv_inj", *extra_power, "-dP_L"], "dP_net", name="node"),
        _static(1.0, "df", "y"), _static(1.0, "m", "df_gov"), _static(1.0 / p.R, "df_gov", "droop"),
        ct.summing_junction(["u", "-droop"], "u_gov", name="blk_u_gov"),
        ct.ss(-_base_tf(base), inputs=["m"], outputs=["u_b"], name="base"),
        ct.summing_junction(["dP_pv_inj", "-dP_L"], "d_actual", name="blk_d_actual"),
    ]
    if dobc is None:
        return blocks + [_static(1.0, "u_b", "u")]
    return blocks + [dobc.observer(y="m", u="u"), ct.summing_junction(["u_b", "-d_hat"], "u", name="blk_u")]


def limited_loop(blocks: Sequence[ct.StateSpace], disturbances: Sequence[str], outputs: Sequence[str],
                 tapped: Sequence[str], limits: Sequence[LimitElement] = (), *, name: str, dt: float,
                 delay: float = 0.0, linear: ClosedLoop | None = None) -> LimitedLoop:
    """A limited loop from a block diagram with the measurement cut ``y → m`` (as :func:`close_loop`).

    Parameters
    ----------
    blocks : sequence of control.StateSpace
        Continuous blocks with named signals; ``m`` is the (delayed) measurement input, ``y`` its source.
    disturbances, outputs : sequence of str
        The loop's inputs and outputs.
    tapped : sequence of str
        The signals limits may act on (each produced by exactly one block).
    limits : sequence of LimitElement
        The elements.
    name, dt, delay
        As for :func:`close_loop`.
    linear : ClosedLoop, optional
        The linear loop, when the caller has the engine's own (default: the untapped diagram, closed).
    """
    ins, outs = list(disturbances), list(outputs)
    if linear is None:
        plain = ct.interconnect(list(blocks), inputs=ins + ["m"], outputs=outs + ["y"])
        linear = close_loop(plain, ins, outs, name=name, dt=dt, delay=delay)
    corrections = [correction_name(s) for s in tapped]
    raws = [raw_name(s) for s in tapped]
    open_sys = ct.interconnect(tap_signals(blocks, tapped), inputs=ins + corrections + ["m"], outputs=outs + raws + ["y"])
    split = close_loop(open_sys, ins + corrections, outs + raws, name=name + " [split]", dt=dt, delay=delay)
    return LimitedLoop(linear, split, tuple(limits))


def lfc_limited_loop(params: LFCParameters = APPENDIX_A_LFC, base: Integral | PID = Integral(0.2),
                     dobc: DOBC | None = None, limits: Sequence[LimitElement] = (), *, delay: float = 0.0,
                     dt: float = DEFAULT_DT) -> LimitedLoop:
    """The islanded LFC loop of :func:`controllers.lfc_loop` with limit elements.

    Parameters
    ----------
    params, base, dobc, delay, dt
        As for :func:`controllers.lfc_loop` (whose loop is the linear part, unchanged).
    limits : sequence of LimitElement
        Elements on signals of :data:`LFC_LIMIT_SIGNALS`, e.g.
        :data:`controllers.limits.DIESEL_LIMITS`.

    Returns
    -------
    LimitedLoop
        Inputs ``dP_pv``, ``dP_L``; the outputs of ``lfc_loop``.
    """
    linear = lfc_loop(params, base, dobc, delay=delay, dt=dt)
    return limited_loop(lfc_blocks(params, base, dobc), ["dP_pv", "dP_L"], list(linear.outputs), LFC_LIMIT_SIGNALS,
                        limits, name=linear.name, dt=dt, delay=delay, linear=linear)

