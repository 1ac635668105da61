"""Measure the ANDES adapter on its bundled cases: timings, sizes, modes, and the replayed worst case.

Run ``python -m examples.andes_check`` (needs ANDES, ``pip install 'wc-dobc[andes]'``). For each
case it prints the wall times of loading, power flow, linearisation and one TDS replay; the
model's size; the largest real part of a mode by ANDES's ``EIG`` and by this adapter; and, for
the worst COI-frequency peak over a box of ±``amplitude`` of every load per period, the linear
peak of each output against ANDES's nonlinear replay at 1 % of the box and at the full box.
For IEEE 39 it also times the worst case over all loads with a system-wide budget (|Σ ΔP| per
period at most ``budget`` of the total load) and reports the process's peak memory.
"""

from __future__ import annotations

import argparse
import resource
import time
import warnings

import control as ct
import numpy as np

from controllers import ClosedLoop
from worstcase import BudgetSet, JointSet, PeriodGrid, worst_case

from . import andes_grid as ag

__all__ = ["OUTPUTS", "peaks", "box_set", "system_budget", "main"]

OUTPUTS = {ag.CASES[0]: ("df_coi", "speeds", "dP_Line_4"), ag.CASES[1]: ("df_coi", "speeds")}
"""Outputs measured per case (Kundur: every machine and one of the three 7–8 tie lines)."""


def box_set(op: ag.OperatingPoint, grid: PeriodGrid, amplitude: float) -> tuple[BudgetSet, ...]:
    """±``amplitude`` [-] of each load's power-flow value per period, one channel per load."""
    return tuple(BudgetSet(c, grid, 0.0, -amplitude * abs(b), amplitude * abs(b)) for c, b in zip(op.channels, op.base))


def system_budget(channels: tuple[BudgetSet, ...], total: float) -> JointSet:
    """The channels with |Σ_i ΔP_i| ≤ ``total`` [p.u.] in every period (a system-wide budget)."""
    n_p = channels[0].grid.n_periods
    rows = np.kron(np.ones((1, len(channels))), np.eye(n_p))
    return JointSet(channels, np.vstack([rows, -rows]), np.full(2 * n_p, total))


def peaks(linear: np.ndarray, replayed: dict[str, np.ndarray], names, t: np.ndarray) -> list[tuple]:
    """Per output: (name, linear peak, its time, replayed peak, its time, relative difference)."""
    rows = []
    for i, name in enumerate(names):
        kl, kr = int(np.argmax(np.abs(linear[i]))), int(np.argmax(np.abs(replayed[name])))
        pl, pr = linear[i][kl], replayed[name][kr]
        rows.append((name, pl, t[kl], pr, t[kr], abs(pr) / abs(pl) - 1.0))
    return rows


def _replay_rows(op, sys_, wc, t, scale):
    inputs = {n: v * scale for n, v in ag.held(wc.inputs, t).items()}
    lin = ct.forced_response(ct.c2d(sys_, t[1] - t[0]), T=t,
                             U=np.array([inputs[n] for n in sys_.input_labels])).outputs
    t0 = time.perf_counter()
    try:
        rep = ag.simulate(op, t, inputs, sys_.output_labels)
    except ag.ReplayError as exc:
        return time.perf_counter() - t0, str(exc)
    return time.perf_counter() - t0, peaks(np.atleast_2d(lin), rep, sys_.output_labels, t)


def _print_rows(label, elapsed, rows):
    print(f"  replay {label} ({elapsed:.1f} s of TDS):")
    if isinstance(rows, str):
        print(f"    {rows}")
        return
    for name, pl, tl, pr, tr, rel in rows:
        print(f"    {name:14s} linear {pl:+.5g} at {tl:5.2f} s   ANDES {pr:+.5g} at {tr:5.2f} s   {rel:+.2%}")


def measure(case: str, amplitude: float, horizon: float, tau: float, dt: float) -> None:
    """Print the measurements of one case (see the module docstring)."""
    op = ag.operating_point(case)
    t0 = time.perf_counter()
    sys_ = ag.linearise(op, OUTPUTS.get(case, ("df_coi", "speeds")), case=case)
    t_lin = time.perf_counter() - t0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ANDES's EIG warns of the ill-conditioning it runs into
        op.system.EIG.run()
    print(f"{case}: load {op.setup_time:.2f} s, power flow + TDS init {op.pflow_time:.2f} s, "
          f"linearisation {t_lin:.2f} s; DAE {op.system.dae.n} states + {op.system.dae.m} algebraic; "
          f"model {sys_.nstates} states x {sys_.ninputs} loads -> {sys_.noutputs} outputs")
    print(f"  largest real part: ANDES EIG {np.max(np.real(op.system.EIG.mu)):+.4g} 1/s "
          f"({len(op.system.EIG.mu)} modes); adapter {np.max(sys_.poles().real):+.4g} 1/s ({sys_.nstates} + 1 zero)")
    grid = PeriodGrid(tau, horizon, tau)
    joint = JointSet(box_set(op, grid, amplitude))
    loop = ClosedLoop.from_system(sys_, dt)
    wc = worst_case(loop, joint, "peak", "df_coi")
    print(f"  worst |df_coi| over ±{amplitude:.0%} of each load: {wc.value:.5g} Hz at {wc.t_peak:.2f} s "
          f"({wc.solve_time:.2f} s)")
    t = np.arange(0.0, horizon + dt / 2, dt)
    for label, scale in (("at 1 % of the box", 0.01), ("at the full box", 1.0)):
        _print_rows(label, *_replay_rows(op, sys_, wc, t, scale))
    if sys_.ninputs > 2:
        budget = system_budget(box_set(op, grid, amplitude), 0.5 * amplitude * float(np.sum(np.abs(op.base))))
        t0 = time.perf_counter()
        wcb = worst_case(loop, budget, "peak", "df_coi")
        print(f"  with |sum dP| <= {0.5 * amplitude:.0%} of the total load per period: {wcb.value:.5g} Hz "
              f"({time.perf_counter() - t0:.1f} s, {wcb.method}, {wcb.status})")
    print(f"  peak memory of this process so far: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


def main(argv=None) -> None:
    """Command line: ``python -m examples.andes_check [--case C ...] [--amplitude A] ...``."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", action="append", help=f"ANDES case (default: {', '.join(ag.CASES)})")
    p.add_argument("--amplitude", type=float, default=0.05, help="box half-width per load [-] (default 0.05)")
    p.add_argument("--horizon", type=float, default=10.0, help="horizon [s] (default 10)")
    p.add_argument("--tau", type=float, default=0.5, help="period [s] (default 0.5)")
    p.add_argument("--dt", type=float, default=0.01, help="sample time and TDS step [s] (default 0.01)")
    args = p.parse_args(argv)
    for case in args.case or ag.CASES:
        measure(case, args.amplitude, args.horizon, args.tau, args.dt)


if __name__ == "__main__":
    main()
