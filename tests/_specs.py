"""The TOML pieces that many test specs share: the paper's LFC controllers and its Table 4 step.

Build a spec from them (``HEADER.format(...) + LFC_PLANT + PAPER_CONTROLLERS + STEP_SOURCE``)
instead of writing the same lines again in every test file.
"""

PAPER_CONTROLLERS = """\
[[controllers]]
name = "Integral"
type = "integral"
K_i = 0.2

[[controllers]]
name = "DOBC"
type = "dobc"
base = "Integral"
q_order = 3
q_lambda = 0.01
"""
"""The paper's Integral LFC (K_i = 0.2) and the DOBC around it (Q order 3, λ = 0.01 s)."""

STEP_SOURCE = """\
[[sources]]
name = "step"
type = "steps"
dP_pv = -0.066
dP_L = 0.133
"""
"""Table 4 Case B: PV drop and load rise [p.u.] at t = 0."""
