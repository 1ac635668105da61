"""Closed-loop assembly: plant + base controller (+ DOBC), with a measurement delay that is τ.

Every loop is built as an *open* continuous system whose measured-output feedback is cut
(input ``m``, output ``y``). Without delay the cut is closed in continuous time and the
loop is discretised once by zero-order hold, which is exact for inputs that are piecewise
constant per sample. With a delay τ ≥ dt (any τ, not only multiples of dt) the cut is
closed through the delayed, linearly interpolated measurement samples
(:mod:`controllers._delay`): the delay is τ itself, without the extra half sample a held
delayed sample adds, and without a Padé approximation.

:meth:`ClosedLoop.from_system` takes any python-control LTI system: a closed loop, or an
open one with the cut ``y → m``; :func:`plant_loop` closes a user's open plant (control
input ``u``, output ``df``) with the integral/PID (+ DOBC) controllers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control as ct
import numpy as np

from plants import APPENDIX_A_AVR, APPENDIX_A_LFC, PAPER_LAB, AVRParameters, LabParameters, LFCParameters
from plants import avr_forward, avr_open_loop, avr_sensor, lab_plant, lfc_nominal_model, lfc_plant

from ._delay import delay_split, delayed_closure
from ._errors import ControllerError, NotALoopError
from .dobc import DOBC
from .pid import PID, Integral
from .qfilter import QFilter

__all__ = [
    "ClosedLoop",
    "lfc_loop",
    "avr_loop",
    "lab_loop",
    "lfc_dobc",
    "avr_dobc",
    "lab_dobc",
    "close_loop",
    "plant_loop",
    "plant_blocks",
    "rename_signals",
    "require_loop",
    "IDEAL_DERIVATIVE_N",
    "DEFAULT_DT",
]

DEFAULT_DT = 1e-3
"""Default sample time [s]: 10× faster than the fastest LFC filter pole (λ = 0.01 s)."""

IDEAL_DERIVATIVE_N = 1e4
"""Derivative filter [rad/s] standing in for an ideal PID derivative (0.1 ms, 10× below dt)."""


@dataclass(frozen=True, slots=True, eq=False)
class ClosedLoop:
    """A discretised closed loop ready for batch simulation.

    Attributes
    ----------
    name : str
        Human-readable label, e.g. ``"LFC DOBC(n=3, λ=0.01) delay=0.02 s"``.
    system : control.StateSpace
        Discrete-time closed loop (sample time ``dt``) with named inputs and outputs. A
        continuous system is discretised here by ZOH at ``dt`` (and kept as ``continuous``);
        a discrete one must have sample time ``dt``.
    dt : float
        Sample time [s].
    delay : float
        Measurement delay [s] (0, or ≥ dt; fractional multiples of dt allowed).
    continuous : control.StateSpace or None
        The continuous closed loop (only when ``delay == 0``).
    open_loop : control.StateSpace or None
        The continuous loop with its measurement cut open (input ``m``, output ``y``), when
        it was built from one: a continuous-time reference can close it another way.
    """

    name: str
    system: ct.StateSpace
    dt: float
    delay: float = 0.0
    continuous: ct.StateSpace | None = None
    open_loop: ct.StateSpace | None = None
    _poles: np.ndarray = field(init=False, repr=False)
    _cache: dict = field(init=False, repr=False)

    def __post_init__(self) -> None:
        sys = _as_state_space(self.system, "system")
        if not (isinstance(self.dt, (int, float)) and math.isfinite(self.dt) and self.dt > 0):
            raise ControllerError(f"ClosedLoop: dt={self.dt!r} must be a finite number > 0 [s]")
        if sys.isctime(strict=True):
            # Stability of a continuous system is judged on its own poles, through its exact ZOH form.
            if self.continuous is None:
                object.__setattr__(self, "continuous", sys)
            sys = _zoh(sys, self.dt)
        elif sys.dt is not True and abs(sys.dt - self.dt) > 1e-12 * self.dt:
            raise ControllerError(f"ClosedLoop: system dt={sys.dt!r} differs from dt={self.dt!r}")
        object.__setattr__(self, "system", sys)
        z = np.linalg.eigvals(self.system.A) if self.system.nstates else np.zeros(0)
        object.__setattr__(self, "_poles", z)
        # Derived matrices (simulator lifting, pulse responses) live with the loop they belong to: a global cache
        # keyed by id() would hand a new loop the matrices of a collected one.
        object.__setattr__(self, "_cache", {})

    @classmethod
    def from_system(cls, system, dt: float, *, delay: float = 0.0, signals: dict[str, str] | None = None,
                    name: str | None = None) -> ClosedLoop:
        """A closed loop from any python-control LTI system.

        Parameters
        ----------
        system : control.StateSpace or control.TransferFunction
            Continuous (discretised by ZOH at ``dt``: exact for piecewise-constant inputs) or
            discrete with sample time ``dt``. Either the closed loop itself, or an open loop
            with a measurement cut (input ``m``, output ``y``, after renaming) that is closed
            here, through the delay if ``delay > 0``.
        dt : float
            Sample time [s].
        delay : float
            Measurement delay [s] on the cut (0, or ≥ dt; needs a continuous system with the cut).
        signals : dict of str to str, optional
            Harness name → the system's name, e.g. ``{"df": "freq_dev", "dP_L": "load"}``.
        name : str, optional
            Label (default: the system's name).

        Raises
        ------
        ControllerError
            A signal that is not in the system, a discrete system with another dt, or a delay
            on a system without the cut.
        """
        sys = rename_signals(_as_state_space(system, "system"), signals or {})
        label = name or sys.name or "user loop"
        cut = "m" in sys.input_labels and "y" in sys.output_labels
        if delay and not cut:
            raise ControllerError(f"ClosedLoop.from_system: delay={delay!r} needs a measurement cut "
                                  f"(input 'm', output 'y'); the system has inputs {sys.input_labels}")
        if not cut:
            return cls(label, sys, dt)
        if not sys.isctime(strict=True):
            raise ControllerError("ClosedLoop.from_system: a measurement cut is closed in continuous time; "
                                  f"system dt={sys.dt!r} is discrete")
        inputs = [i for i in sys.input_labels if i != "m"]
        outputs = [o for o in sys.output_labels if o != "y"]
        return close_loop(sys, inputs, outputs, name=label, dt=dt, delay=delay)

    @property
    def inputs(self) -> tuple[str, ...]:
        return tuple(self.system.input_labels)

    @property
    def outputs(self) -> tuple[str, ...]:
        return tuple(self.system.output_labels)

    @property
    def poles_z(self) -> np.ndarray:
        """Discrete closed-loop poles (z-plane)."""
        return self._poles

    @property
    def poles(self) -> np.ndarray:
        """Closed-loop poles [rad/s]: continuous poles, or log(z)/dt of the discrete loop.

        Delay-register poles at z = 0 map to −inf and are omitted.
        """
        if self.continuous is not None:
            return np.sort_complex(self.continuous.poles())
        z = self._poles[np.abs(self._poles) > 1e-12]
        return np.sort_complex(np.log(z.astype(complex)) / self.dt)

    @property
    def spectral_radius(self) -> float:
        """max |z| of the discrete loop; < 1 means asymptotically stable."""
        return float(np.max(np.abs(self._poles))) if self._poles.size else 0.0

    @property
    def stable(self) -> bool:
        """True when every discrete pole is strictly inside the unit circle."""
        return self.spectral_radius < 1.0 - 1e-12

    @property
    def slowest_pole(self) -> complex:
        """The pole [rad/s] with the largest real part (dominant mode)."""
        p = self.poles
        return complex(p[np.argmax(p.real)])


def _gain(k: float, inp: str, out: str, name: str) -> ct.StateSpace:
    return ct.ss([], [], [], [[k]], inputs=[inp], outputs=[out], name=name)


def require_loop(value: object, owner: str, name: str = "loop") -> ClosedLoop:
    """``value`` if it is a :class:`ClosedLoop`; else ``NotALoopError`` naming ``owner``'s argument ``name``."""
    if not isinstance(value, ClosedLoop):
        hint = (" (wrap a python-control system with ClosedLoop.from_system(system, dt))"
                if isinstance(value, ct.InputOutputSystem) else "")
        raise NotALoopError(f"{owner}: {name}={type(value).__name__}: must be a controllers.ClosedLoop{hint}")
    return value


def _as_state_space(system, what: str) -> ct.StateSpace:
    if isinstance(system, ct.TransferFunction):
        return ct.ss(system)
    if not isinstance(system, ct.StateSpace):
        raise ControllerError(f"{what}={type(system).__name__}: must be a python-control StateSpace or "
                              "TransferFunction")
    return system


def _zoh(sys: ct.StateSpace, dt: float) -> ct.StateSpace:
    disc = ct.c2d(sys, dt, method="zoh")
    return ct.ss(disc.A, disc.B, disc.C, disc.D, dt, inputs=list(sys.input_labels),
                 outputs=list(sys.output_labels), name=sys.name)


def rename_signals(sys: ct.StateSpace, signals: dict[str, str]) -> ct.StateSpace:
    """``sys`` with the user's signal names replaced by the harness names (``signals``: harness → user)."""
    ins, outs = list(sys.input_labels), list(sys.output_labels)
    for harness, user in signals.items():
        if user in ins:
            ins[ins.index(user)] = harness
        elif user in outs:
            outs[outs.index(user)] = harness
        else:
            raise ControllerError(f"signals.{harness}={user!r}: not a signal of the system; inputs {ins}, "
                                  f"outputs {outs}")
    for labels, kind in ((ins, "input"), (outs, "output")):
        dup = {x for x in labels if labels.count(x) > 1}
        if dup:
            raise ControllerError(f"signals: {kind}s {sorted(dup)} appear twice after renaming")
    return ct.ss(sys.A, sys.B, sys.C, sys.D, sys.dt, inputs=ins, outputs=outs, name=sys.name)


def close_loop(open_sys: ct.StateSpace, inputs: list[str], outputs: list[str], *,
               name: str, dt: float, delay: float) -> ClosedLoop:
    """Close the measurement cut ``y → m`` of ``open_sys``, delayed by ``delay`` [s] (0 or ≥ dt)."""
    n, eps = delay_split(delay, dt)
    ins, outs = list(open_sys.input_labels), list(open_sys.output_labels)
    di, mi = [ins.index(i) for i in inputs], [ins.index("m")]
    oi, yi = [outs.index(o) for o in outputs], [outs.index("y")]
    a, b, c, d = (np.asarray(x, dtype=float) for x in (open_sys.A, open_sys.B, open_sys.C, open_sys.D))
    if n == 0 and eps == 0:
        # m = y closed by algebra (ct.interconnect would linearise the block diagram numerically,
        # the largest cost of assembling a loop): m = (I − D_ym)⁻¹ (C_y x + D_yd d).
        gain = np.linalg.solve(np.eye(len(yi)) - d[np.ix_(yi, mi)], np.hstack([c[yi], d[np.ix_(yi, di)]]))
        bm, dm = b[:, mi], d[np.ix_(oi, mi)]
        nx = a.shape[0]
        cont = ct.ss(a + bm @ gain[:, :nx], b[:, di] + bm @ gain[:, nx:], c[oi] + dm @ gain[:, :nx],
                     d[np.ix_(oi, di)] + dm @ gain[:, nx:], inputs=inputs, outputs=outputs)
        return ClosedLoop(name, _zoh(cont, dt), dt, 0.0, cont, open_sys)
    if np.any(d[np.ix_(yi, di + mi)] != 0):
        raise ControllerError(f"{name}: the measurement y has feedthrough; a delayed cut needs y = C x")
    ad, bd, cd, dd = delayed_closure(a, b[:, di], b[:, mi], c[yi], c[oi], d[np.ix_(oi, di)], d[np.ix_(oi, mi)],
                                     dt, delay)
    disc = ct.ss(ad, bd, cd, dd, dt, inputs=inputs, outputs=outputs)
    return ClosedLoop(name, disc, dt, float(delay), None, open_sys)


def _controller_ss(c: Integral | PID) -> ct.TransferFunction:
    if isinstance(c, PID) and not c.is_proper:
        c = PID(c.K_p, c.K_i, c.K_d, N=IDEAL_DERIVATIVE_N)
    if not isinstance(c, (Integral, PID)):
        raise ControllerError(f"base controller={c!r} must be Integral or PID")
    return c.tf()


def _label(kind: str, base: Integral | PID, dobc: DOBC | None, delay: float) -> str:
    b = f"Integral(K_i={base.K_i:g})" if isinstance(base, Integral) else (
        f"PID({base.K_p:g},{base.K_i:g},{base.K_d:g})")
    d = f" + DOBC(n={dobc.q.order}, λ={dobc.q.lam:g})" if dobc else ""
    return f"{kind} {b}{d}" + (f" delay={delay:g} s" if delay else "")


def lfc_dobc(params: LFCParameters = APPENDIX_A_LFC, order: int = 3, lam: float = 0.01,
             nominal: ct.TransferFunction | None = None) -> DOBC:
    """DOBC for the LFC loop; default nominal = droop-closed chain, Q = 1/(0.01s+1)³ (docs/reproduction.md)."""
    return DOBC(QFilter(order, lam), lfc_nominal_model(params) if nominal is None else nominal)


def lfc_loop(params: LFCParameters = APPENDIX_A_LFC, base: Integral | PID = Integral(0.2),
             dobc: DOBC | None = None, *, delay: float = 0.0, dt: float = DEFAULT_DT) -> ClosedLoop:
    """Islanded LFC closed loop (paper Fig. LFC), optionally with DOBC and a measurement delay.

    The measured frequency Δf_m (delayed by ``delay`` [s]) feeds the droop 1/R, the base
    controller on the error −Δf_m, and the DOBC; u = u_base − d̂ is the governor set-point.

    Inputs ``dP_pv``, ``dP_L`` [p.u.]; outputs ``df`` [Hz], ``u``, ``dP_DG``, ``dP_pv_inj``,
    ``d_actual`` = ΔP_PV,inj − ΔP_L [p.u.] and, with DOBC, ``d_hat`` [p.u.].
    """
    blocks = [
        lfc_plant(params),
        ct.summing_junction(["u", "-droop"], "u_gov", name="gov_in"),
        _gain(1.0 / params.R, "m", "droop", "droop"),
        ct.ss(-_controller_ss(base), inputs=["m"], outputs=["u_b"], name="base"),
        _gain(1.0, "df", "y", "sensor"),
        ct.summing_junction(["dP_pv_inj", "-dP_L"], "d_actual", name="d_act"),
    ]
    outputs = ["df", "u", "dP_DG", "dP_pv_inj", "d_actual"]
    if dobc is None:
        blocks.append(_gain(1.0, "u_b", "u", "u_sum"))
    else:
        blocks += [dobc.observer(y="m", u="u"), ct.summing_junction(["u_b", "-d_hat"], "u", name="u_sum")]
        outputs.append("d_hat")
    open_sys = ct.interconnect(blocks, inputs=["dP_pv", "dP_L", "m"], outputs=outputs + ["y"])
    return close_loop(open_sys, ["dP_pv", "dP_L"], outputs, name=_label("LFC", base, dobc, delay),
                      dt=dt, delay=delay)


def avr_loop(params: AVRParameters = APPENDIX_A_AVR, base: PID = PID(0.5302, 0.4001, 0.1787),
             dobc: DOBC | None = None, *, structure: str = "feedforward", delay: float = 0.0,
             dt: float = DEFAULT_DT) -> ClosedLoop:
    """AVR closed loop (paper Fig. AVR): PID on e = V_ref − V_s in the forward path, sensor in feedback.

    An ideal derivative is realised with N = :data:`IDEAL_DERIVATIVE_N`. DOBC structures
    (the paper does not state one, docs/reproduction.md):

    ``"feedforward"``
        u = PID(e) + Q·G_n⁻¹·V_ref, an inverse-model feed-forward (the closest found).
    ``"observer"``
        the textbook DOB on the measured voltage, u = PID(e) − d̂; with an exact nominal
        model it leaves a reference step unchanged.

    Inputs ``V_ref`` [p.u.]; outputs ``Vt``, ``Vs`` [p.u.], ``u``, ``e``, the terminal-voltage
    deviation ``dVt`` = V_t − V_ref [p.u.] and (observer) ``d_hat``.
    """
    if structure not in ("feedforward", "observer"):
        raise ControllerError(f"avr_loop: structure={structure!r} must be 'feedforward' or 'observer'")
    blocks = [
        avr_forward(params),
        avr_sensor(params),
        ct.summing_junction(["V_ref", "-m"], "e", name="err"),
        ct.ss(_controller_ss(base), inputs=["e"], outputs=["u_b"], name="base"),
        _gain(1.0, "Vs", "y", "meas_out"),
        ct.summing_junction(["Vt", "-V_ref"], "dVt", name="dev"),
    ]
    outputs = ["Vt", "Vs", "u", "e", "dVt"]
    if dobc is None:
        blocks.append(_gain(1.0, "u_b", "u", "u_sum"))
    elif structure == "feedforward":
        blocks += [ct.ss(dobc.q_inverse(), inputs=["V_ref"], outputs=["u_ff"], name="ff"),
                   ct.summing_junction(["u_b", "u_ff"], "u", name="u_sum")]
    else:
        blocks += [dobc.observer(y="m", u="u"), ct.summing_junction(["u_b", "-d_hat"], "u", name="u_sum")]
        outputs.append("d_hat")
    open_sys = ct.interconnect(blocks, inputs=["V_ref", "m"], outputs=outputs + ["y"])
    label = _label("AVR", base, dobc, delay) + (f" [{structure}]" if dobc else "")
    return close_loop(open_sys, ["V_ref"], outputs, name=label, dt=dt, delay=delay)


def avr_dobc(params: AVRParameters = APPENDIX_A_AVR, order: int = 4, lam: float = 0.01) -> DOBC:
    """AVR DOBC with G_n = G(s) of Eq. 15 and Q = 1/(λs+1)⁴ (paper Eq. 16, λ = 0.01)."""
    return DOBC(QFilter(order, lam), avr_open_loop(params))


def lab_loop(params: LabParameters = PAPER_LAB, base: Integral = Integral(0.01), dobc: DOBC | None = None,
             *, delay: float = 0.0, dt: float = 1e-4) -> ClosedLoop:
    """Laboratory loop: identified plant y = G(u + d), integral on −y, optional DOBC.

    The default dt = 0.1 ms resolves the plant's fast pole (≈ −287 rad/s).
    Inputs ``d`` (input disturbance, duty-cycle units); outputs ``y`` [Hz], ``u``, ``d_actual``
    and, with DOBC, ``d_hat``.
    """
    blocks = [
        ct.ss(lab_plant(params), inputs=["u_in"], outputs=["y_p"], name="plant"),
        ct.summing_junction(["u", "d"], "u_in", name="dist"),
        ct.ss(-_controller_ss(base), inputs=["m"], outputs=["u_b"], name="base"),
        _gain(1.0, "y_p", "y", "meas_out"),
        _gain(1.0, "y_p", "y_out", "out"),
        _gain(1.0, "d", "d_actual", "d_act"),
    ]
    outputs = ["y_out", "u", "d_actual"]
    if dobc is None:
        blocks.append(_gain(1.0, "u_b", "u", "u_sum"))
    else:
        blocks += [dobc.observer(y="m", u="u"), ct.summing_junction(["u_b", "-d_hat"], "u", name="u_sum")]
        outputs.append("d_hat")
    open_sys = ct.interconnect(blocks, inputs=["d", "m"], outputs=outputs + ["y"])
    return close_loop(open_sys, ["d"], outputs, name=_label("Lab", base, dobc, delay), dt=dt, delay=delay)


def lab_dobc(params: LabParameters = PAPER_LAB, order: int = 2, lam: float = 0.02) -> DOBC:
    """Lab DOBC: G_n = the identified plant, Q = 1/(0.02s+1)² (paper Eq. 17)."""
    return DOBC(QFilter(order, lam), ct.tf(lab_plant(params)))


def plant_blocks(plant: ct.StateSpace, base: Integral | PID, dobc: DOBC | None = None
                 ) -> tuple[list[ct.StateSpace], list[str], list[str]]:
    """The diagram :func:`plant_loop` closes: blocks, disturbance inputs and loop outputs.

    The blocks carry the named signals ``u_b`` (base controller output), ``u`` (control
    input) and, with DOBC, ``d_hat``; the measurement is cut as ``y`` → ``m`` (as
    :func:`close_loop` expects), so a caller may tap any of them (limits, see
    :func:`controllers.limited_loop`).

    Raises
    ------
    ControllerError
        As :func:`plant_loop`.
    """
    plant = _as_state_space(plant, "plant")
    if not plant.isctime(strict=True):
        raise ControllerError(f"plant_loop: plant dt={plant.dt!r}: the plant must be continuous")
    for sig, labels in (("u", plant.input_labels), ("df", plant.output_labels)):
        if sig not in labels:
            raise ControllerError(f"plant_loop: signal {sig!r} missing; the plant has {list(labels)}")
    disturbances = [i for i in plant.input_labels if i != "u"]
    if not disturbances:
        raise ControllerError("plant_loop: the plant has no disturbance input besides 'u'")
    outputs = list(plant.output_labels) + ["u"]
    blocks = [ct.ss(plant.A, plant.B, plant.C, plant.D, inputs=list(plant.input_labels),
                    outputs=list(plant.output_labels), name="plant"),
              ct.ss(-_controller_ss(base), inputs=["m"], outputs=["u_b"], name="base"),
              _gain(1.0, "df", "y", "sensor")]
    if dobc is None:
        blocks.append(_gain(1.0, "u_b", "u", "u_sum"))
    else:
        blocks += [dobc.observer(y="m", u="u"), ct.summing_junction(["u_b", "-d_hat"], "u", name="u_sum")]
        outputs.append("d_hat")
    return blocks, disturbances, outputs


def plant_loop(plant: ct.StateSpace, base: Integral | PID, dobc: DOBC | None = None, *, delay: float = 0.0,
               dt: float = DEFAULT_DT, name: str = "model") -> ClosedLoop:
    """Close a user's open plant with a base controller (+ DOBC) on its delayed output ``df``.

    The measured Δf_m (delayed by ``delay`` [s]) feeds the base controller on the error
    −Δf_m and the DOBC; u = u_base − d̂ drives the plant's control input ``u`` (the LFC
    convention of :func:`lfc_loop`, whose droop a user plant includes itself).

    Parameters
    ----------
    plant : control.StateSpace
        Continuous open plant with input ``u``, disturbance inputs and output ``df`` (harness
        names, see :func:`rename_signals`); any other outputs are passed through.
    base, dobc : controllers
        As for :func:`lfc_loop`.

    Returns
    -------
    ClosedLoop
        Inputs: the plant's inputs other than ``u``; outputs: the plant's outputs, ``u`` and,
        with DOBC, ``d_hat``.
    """
    blocks, disturbances, outputs = plant_blocks(plant, base, dobc)
    open_sys = ct.interconnect(blocks, inputs=disturbances + ["m"], outputs=outputs + ["y"])
    return close_loop(open_sys, disturbances, outputs, name=f"{name} {_label('', base, dobc, delay).strip()}",
                      dt=dt, delay=delay)
