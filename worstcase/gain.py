"""Peak-to-peak (ℓ∞ → ℓ∞) gain of a sampled loop: the ℓ1 norm of its impulse response.

As the period τ of the piecewise-constant disturbance shrinks to the sample time dt and the
horizon grows, the worst peak over a symmetric box |u_k| ≤ w tends to w·Σ_k |h_k|, the ℓ1
norm of the discrete impulse response h_0 = D, h_k = C A^{k−1} B (python-control's ``norm``
offers only the 2- and ∞-norms). :func:`peak_gain` sums |h_k| in lifted blocks and brackets
the rest with a Lyapunov certificate:

* with A_L = A^L and any invertible R (here P = RᵀR solves A_Lᵀ P A_L − P = −I), the P-norm
  contracts, ‖A_L z‖_P ≤ ρ‖z‖_P with ρ = ‖R A_L R⁻¹‖₂ < 1;
* one block of L samples from state z contributes Σ_{r<L} |C A^r z| ≤ γ‖z‖_P with
  γ = Σ_r ‖C A^r R⁻¹‖₂;
* so after K samples (state x_K = A^{K−1}B of the impulse response) the tail is at most
  γ‖x_K‖_P / (1 − ρ).

ρ and γ are computed from R directly, so the bound holds whatever the accuracy of the
Lyapunov solve; a rounding margin covers the floating-point sums.

A pole near the unit circle needs long blocks and many samples. :func:`peak_gain` refuses,
before allocating anything, a loop whose slowest mode needs more than ``max_samples`` samples
to fall below ``rtol``, or whose blocks need more than ``max_memory`` (``PeakGainSizeError``,
naming the memory).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from controllers import ClosedLoop, UnstableLoopError, require_loop
from controllers.memory import default_max_memory

__all__ = ["PeakGain", "PeakGainSizeError", "peak_gain", "peak_gain_bytes", "PEAK_GAIN_RTOL"]

PEAK_GAIN_RTOL = 1e-4
"""Default relative bracket (bound − value)/value at which :func:`peak_gain` stops."""
_BLOCK = 1024
# Blocks summed between two tail bounds (65 536 samples = 65.5 s at dt = 1 ms).
_BLOCKS_PER_CHECK = 64
_EPS = float(np.finfo(float).eps)
_PY_FLOAT_BYTES = 32  # one float of the exactly rounded sum's list: the object (24 B) and its pointer


class PeakGainSizeError(ValueError):
    """:func:`peak_gain` would need more samples or memory than its limits allow."""


def peak_gain_bytes(n_states: int, block: int) -> int:
    """Peak memory of :func:`peak_gain` on a loop of ``n_states`` states with blocks of ``block`` samples [B].

    The observability rows C A^r and their product with R⁻¹ (``block`` × ``n_states`` each),
    one check's block of |h_k| and its copy, and the list the exactly rounded sum reads.
    """
    samples = block * _BLOCKS_PER_CHECK
    return 8 * (2 * block * n_states + 4 * n_states**2) + samples * (16 + _PY_FLOAT_BYTES)


def _slow_mode_samples(A: np.ndarray, rtol: float) -> float:
    """Samples until the slowest mode r^k of ``A`` falls below ``rtol``: ln(rtol)/ln(r)."""
    r = float(np.max(np.abs(np.linalg.eigvals(A))))
    return math.inf if r >= 1 else (0.0 if r == 0 else math.log(rtol) / math.log(r))


@dataclass(frozen=True, slots=True)
class PeakGain:
    """Certified ℓ1 norm of one input → output impulse response.

    Attributes
    ----------
    value : float
        Σ_{k < n_samples} |h_k| [output unit / input unit]: attained (the input sign(h_{N−k})
        reaches it at sample N), so a lower bound on the gain.
    bound : float
        Certified upper bound on the gain (value + tail bound + rounding margin).
    n_samples : int
        Impulse-response samples summed.
    input, output : str
        The signal names.
    """

    value: float
    bound: float
    n_samples: int
    input: str
    output: str

    @property
    def rel_gap(self) -> float:
        """(bound − value)/value [-] (0 for a zero gain)."""
        return (self.bound - self.value) / self.value if self.value > 0 else 0.0


def _contraction(A: np.ndarray, L: int) -> tuple[np.ndarray, np.ndarray, float]:
    """A^L, a factor R of a Lyapunov matrix of A^L, and ρ = ‖R A^L R⁻¹‖₂."""
    a_l = np.linalg.matrix_power(A, L)
    P = sla.solve_discrete_lyapunov(a_l.T, np.eye(A.shape[0]))
    P = (P + P.T) / 2
    R = sla.cholesky(P)  # P = RᵀR
    rho = float(np.linalg.norm(R @ a_l @ np.linalg.inv(R), 2))
    return a_l, R, rho


def _check_size(name: str, n: int, L: int, needed: float, rtol: float, max_samples: int,
                max_memory: int | None) -> None:
    limit = default_max_memory() if max_memory is None else max_memory
    need = peak_gain_bytes(n, L)
    memory = f"{need / 2**30:.3g} GiB of memory (blocks of {L} samples x {n} states)"
    if needed > max_samples:
        raise PeakGainSizeError(f"peak_gain: loop {name!r} needs about {needed:.3g} samples (its slowest mode falls "
                                f"below rtol={rtol!r} after ln(rtol)/ln(r) samples), more than "
                                f"max_samples={max_samples!r}, and {memory}")
    if need > limit:
        raise PeakGainSizeError(f"peak_gain: loop {name!r} needs about {memory}, more than "
                                f"max_memory={limit / 2**30:.3g} GiB")


def peak_gain(loop: ClosedLoop, input: str, output: str, rtol: float = PEAK_GAIN_RTOL,
              max_samples: int = 50_000_000, max_memory: int | None = None) -> PeakGain:
    """ℓ1 norm of the sampled loop's impulse response from ``input`` to ``output``.

    Parameters
    ----------
    loop : ClosedLoop
        A stable discrete closed loop.
    input, output : str
        Signal names of ``loop``.
    rtol : float
        Stop when the certified bracket (bound − value)/value is at most this [-].
    max_samples : int
        Give up (``RuntimeError`` naming the bracket reached) beyond this many samples; refuse
        up front (``PeakGainSizeError``) a loop whose slowest mode needs more.
    max_memory : int, optional
        Refuse (``PeakGainSizeError``, before allocating) a loop whose blocks need more memory
        than this [B] (:func:`peak_gain_bytes`). Default: half of the machine's physical memory,
        as the campaigns' ``--max-memory``.

    Returns
    -------
    PeakGain
        ``value ≤ ‖h‖₁ ≤ bound``.

    Raises
    ------
    NotALoopError
        ``loop`` is not a :class:`controllers.ClosedLoop` (a bare python-control system).
    PeakGainSizeError
        The loop needs more than ``max_samples`` samples or ``max_memory`` bytes.
    """
    require_loop(loop, "peak_gain")
    if input not in loop.inputs:
        raise ValueError(f"peak_gain: input={input!r} is not a loop input {list(loop.inputs)}")
    if output not in loop.outputs:
        raise ValueError(f"peak_gain: output={output!r} is not a loop output {list(loop.outputs)}")
    if not (isinstance(rtol, float | int) and 0 < rtol < 1):
        raise ValueError(f"peak_gain: rtol={rtol!r} must be in (0, 1)")
    if isinstance(max_samples, bool) or not isinstance(max_samples, int) or max_samples < 1:
        raise ValueError(f"peak_gain: max_samples={max_samples!r} must be an integer >= 1")
    if max_memory is not None and (isinstance(max_memory, bool) or not isinstance(max_memory, int)
                                   or max_memory < 1):
        raise ValueError(f"peak_gain: max_memory={max_memory!r} must be an integer >= 1 [B] or None")
    if not loop.stable:
        raise UnstableLoopError(f"peak_gain: loop {loop.name!r} is unstable (spectral radius="
                                f"{loop.spectral_radius:.6f}): its peak-to-peak gain is infinite")
    sys = loop.system
    i, j = loop.inputs.index(input), loop.outputs.index(output)
    A = np.asarray(sys.A, float)
    b = np.asarray(sys.B, float)[:, i]
    c = np.asarray(sys.C, float)[j]
    d = float(np.asarray(sys.D, float)[j, i])
    n = A.shape[0]
    if n == 0:
        return PeakGain(abs(d), abs(d), 1, input, output)
    L = _BLOCK
    a_l, R, rho = _contraction(A, L)
    while rho >= 0.99 and L < max_samples:  # slow modes: longer blocks contract more
        L *= 4
        a_l, R, rho = _contraction(A, L)
    _check_size(loop.name, n, L, _slow_mode_samples(A, rtol), rtol, max_samples, max_memory)
    obs = np.empty((L, n))  # C A^r
    row = c.copy()
    for r in range(L):
        obs[r] = row
        row = row @ A
    r_inv = np.linalg.inv(R)
    gamma = float(np.sum(np.linalg.norm(obs @ r_inv, axis=1)))
    total, k, x = abs(d), 1, b.copy()  # x = A^{k−1} b: the state after the impulse at sample k
    while True:
        states = np.empty((n, _BLOCKS_PER_CHECK))
        for m in range(_BLOCKS_PER_CHECK):
            states[:, m] = x
            x = a_l @ x
        block = np.abs(obs @ states)
        total += math.fsum(block.ravel().tolist())
        k += L * _BLOCKS_PER_CHECK
        tail = gamma * float(np.linalg.norm(R @ x)) / (1.0 - rho)
        # Rounding: each |h_k| carries ~n eps of its own size; the sums are exactly rounded (fsum).
        margin = 4 * (n + L) * _EPS * total
        bound = total + tail * (1 + 1e-12) + margin
        if bound - total <= rtol * total or (total == 0.0 and tail == 0.0):
            return PeakGain(total, bound, k, input, output)
        if k >= max_samples:
            raise RuntimeError(f"peak_gain: bracket (bound − value)/value={(bound - total) / total:.3g} > rtol={rtol!r} "
                               f"after max_samples={max_samples!r}")
