"""Disturbance observer (DOB) add-on: d̂ = Q·G_n⁻¹·y − Q·u (paper Eqs. 9-11)."""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from ._errors import ControllerError, FilterOrderError
from .qfilter import QFilter

__all__ = ["DOBC", "relative_degree"]


def relative_degree(g: ct.TransferFunction) -> int:
    """Relative degree (deg den − deg num) of a SISO transfer function."""
    if not isinstance(g, ct.TransferFunction) or g.ninputs != 1 or g.noutputs != 1:
        raise ControllerError(f"relative_degree: g={type(g).__name__}: must be a SISO control.TransferFunction")
    num = np.trim_zeros(np.atleast_1d(np.squeeze(g.num[0][0])), "f")
    den = np.trim_zeros(np.atleast_1d(np.squeeze(g.den[0][0])), "f")
    return len(den) - len(num)


@dataclass(frozen=True, slots=True, eq=False)
class DOBC:
    """Disturbance observer wrapped around a base controller.

    The estimate d̂ = Q G_n⁻¹ y − Q u is subtracted from the base controller's output,
    u = u_base − d̂. ``Q G_n⁻¹`` must be proper, so the filter order must be at least the
    relative degree of G_n.

    Attributes
    ----------
    q : QFilter
        The low-pass filter Q(s).
    nominal : control.TransferFunction
        Nominal model G_n from control input u to measured output y (minimum phase).
    """

    q: QFilter
    nominal: ct.TransferFunction

    def __post_init__(self) -> None:
        if not isinstance(self.q, QFilter):
            raise ControllerError(f"DOBC: q={self.q!r} must be a QFilter")
        g = self.nominal
        if not isinstance(g, ct.TransferFunction) or g.ninputs != 1 or g.noutputs != 1:
            raise ControllerError(f"DOBC: nominal={g!r} must be a SISO TransferFunction")
        rd = relative_degree(g)
        if self.q.order < rd:
            raise FilterOrderError(
                f"DOBC: Q-filter order={self.q.order} is below the relative degree={rd} of the "
                "nominal model, so Q·G_n⁻¹ would be improper"
            )
        zeros = np.atleast_1d(g.zeros())
        if zeros.size and np.max(zeros.real) >= 0:
            raise ControllerError(
                f"DOBC: nominal model has a zero at {zeros[np.argmax(zeros.real)]:.4g}: "
                "G_n⁻¹ would be unstable"
            )

    def q_inverse(self) -> ct.TransferFunction:
        """Q(s)·G_n⁻¹(s), the measurement branch of the observer (proper)."""
        g = self.nominal
        q = self.q.tf()
        return ct.minreal(ct.tf(np.polymul(q.num[0][0], g.den[0][0]),
                                np.polymul(q.den[0][0], g.num[0][0])), verbose=False)

    def observer(self, y: str = "y", u: str = "u") -> ct.StateSpace:
        """The estimator as a state-space system with inputs (``y``, ``u``), output ``d_hat``.

        ``y`` and ``u`` name the signals it is wired to in a larger interconnection.
        """
        qi = ct.ss(self.q_inverse(), inputs=[y], outputs=["dob_a"], name="q_ginv")
        qu = ct.ss(self.q.tf(), inputs=[u], outputs=["dob_b"], name="q_u")
        diff = ct.summing_junction(["dob_a", "-dob_b"], "d_hat", name="dob_sum")
        return ct.interconnect([qi, qu, diff], inputs=[y, u], outputs=["d_hat"], name="dob")
