"""Peak-to-peak gain: closed forms (first order, lightly damped second order) and the τ = dt worst case."""

import control as ct
import numpy as np
import pytest
from scipy import integrate

from controllers import ClosedLoop, NotALoopError, UnstableLoopError, lfc_dobc, lfc_loop
from worstcase import BudgetSet, JointSet, PeakGainSizeError, PeriodGrid, peak_gain, peak_gain_bytes, worst_peak

DT = 1e-3


def _sampled(num, den, dt=DT) -> ClosedLoop:
    g = ct.ss(ct.tf(num, den), inputs=["u"], outputs=["y"])
    return ClosedLoop("test", ct.c2d(g, dt, "zoh"), dt, continuous=g)


def test_first_order_is_dc_gain():
    # K/(Ts+1): the impulse response is positive, so its ℓ1 norm is its integral, the DC gain K.
    g = peak_gain(_sampled([2.5], [0.3, 1.0]), "u", "y")
    assert g.value <= 2.5 * (1 + 1e-12) and g.bound >= 2.5 * (1 - 1e-12)
    assert g.value == pytest.approx(2.5, rel=1e-4) and g.rel_gap <= 1e-4


def _second_order_step(t, zeta, wn):
    wd = wn * np.sqrt(1 - zeta**2)
    return 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))


@pytest.mark.parametrize("zeta", [0.05, 0.2])
def test_lightly_damped_second_order(zeta):
    wn = 2 * np.pi
    g = peak_gain(_sampled([wn**2], [1, 2 * zeta * wn, wn**2]), "u", "y")
    # Independent value 1: the ZOH impulse response is h_k = s(k dt) − s((k−1) dt) with the
    # analytic step response s; 200 s leaves a tail below e^{−ζωT}/ζ < 1e-15.
    t = np.arange(0, 200_001) * DT
    discrete = np.sum(np.abs(np.diff(_second_order_step(t, zeta, wn))))
    assert g.value <= discrete * (1 + 1e-9) and g.bound >= discrete * (1 - 1e-9)
    assert g.rel_gap <= 1e-3
    # Independent value 2: ∫|h(t)| of the continuous system by quad between zero crossings
    # (h ∝ e^{−ζωt} sin(ω_d t)); sampling loses O(dt²) per crossing, far below 1e-4.
    wd = wn * np.sqrt(1 - zeta**2)
    h = lambda s: wn / np.sqrt(1 - zeta**2) * np.exp(-zeta * wn * s) * np.sin(wd * s)
    cont = sum(abs(integrate.quad(h, m * np.pi / wd, (m + 1) * np.pi / wd, epsabs=1e-14)[0]) for m in range(400))
    assert g.value == pytest.approx(cont, rel=1e-4)


def test_tau_dt_worst_case_approaches_peak_gain():
    # Box |u| ≤ w with τ = dt: the worst peak over 20 s is w·Σ_{k ≤ 20 s}|h_k| ≤ w·‖h‖₁ (second method).
    loop = lfc_loop(dobc=lfc_dobc(), dt=0.01)
    g = peak_gain(loop, "dP_L", "df")
    grid = PeriodGrid(0.0, 20.0, 0.01)
    wc = worst_peak(loop, JointSet((BudgetSet("dP_L", grid, 0.0, -0.1, 0.1),)))
    assert wc.value <= 0.1 * g.bound * (1 + 1e-12)
    assert wc.value == pytest.approx(0.1 * g.value, rel=1e-3)


@pytest.mark.parametrize("kw,err,needle", [
    ({"input": "nope"}, ValueError, "input='nope'"),
    ({"output": "nope"}, ValueError, "output='nope'"),
    ({"rtol": 0.0}, ValueError, "rtol=0.0"),
    ({"rtol": 1.0}, ValueError, "rtol=1.0"),
    ({"max_samples": 0}, ValueError, "max_samples=0"),
    ({"max_samples": 1e6}, ValueError, "max_samples=1000000.0"),
    ({"max_memory": 0}, ValueError, "max_memory=0"),
    ({"max_memory": True}, ValueError, "max_memory=True"),
    ({"loop": ct.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], DT, inputs=["u"], outputs=["y"])}, NotALoopError,
     "loop=StateSpace: must be a controllers.ClosedLoop"),
    ({"loop": None}, NotALoopError, "loop=NoneType"),
], ids=["input", "output", "rtol0", "rtol1", "max_samples0", "max_samples_float", "max_memory0", "max_memory_bool",
        "statespace", "none"])
def test_bad_input(kw, err, needle):
    args = {"loop": _sampled([1.0], [1.0, 1.0]), "input": "u", "output": "y"} | kw
    with pytest.raises(err, match=needle):
        peak_gain(**args)


def _pole(p: float) -> ClosedLoop:
    return ClosedLoop("slow", ct.ss([[p]], [[1.0]], [[1.0]], [[0.0]], DT, inputs=["u"], outputs=["y"]), DT)


@pytest.mark.parametrize("p", [1 - 1e-9, 1 - 1e-7])
def test_a_pole_near_one_is_refused_before_allocating(p):
    # ln(1e-4)/ln(p) ≈ 9.2/(1 − p) samples > the default 5e7: refused with the memory its blocks
    # would need (it used to allocate 22 GB at 1 − 1e-9, and to fail after 13 s at 1 − 1e-7).
    with pytest.raises(PeakGainSizeError, match=r"needs about 9\.21e\+0[79] samples.*GiB of memory"):
        peak_gain(_pole(p), "u", "y")


def test_the_memory_limit_is_a_parameter():
    # 1 − 1e-6 needs blocks of 16 384 samples (ρ = p^L < 0.99 at L ≥ 10 050): peak_gain_bytes of them.
    need = peak_gain_bytes(1, 16384)
    with pytest.raises(PeakGainSizeError, match=r"more than max_memory="):
        peak_gain(_pole(1 - 1e-6), "u", "y", max_memory=need - 1)
    p = 1 - 1e-6
    g = peak_gain(_pole(p), "u", "y", max_memory=need)
    # Independent value: Σ p^k = 1/(1 − p) of the float p (a positive impulse response); the bracket holds it.
    assert g.value <= 1 / (1 - p) * (1 + 1e-12) and g.bound >= 1 / (1 - p) * (1 - 1e-12)


def test_unstable_rejected():
    with pytest.raises(UnstableLoopError, match="unstable"):
        peak_gain(_sampled([1.0], [1.0, -1.0]), "u", "y")
