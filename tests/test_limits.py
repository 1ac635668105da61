"""Limit elements: bad values are named, each element's clip form gives its textbook law on
hand-computed samples, wide elements are the identity, and a new element is one class."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

from controllers import (DIESEL_GOVERNOR_DEADBAND, DIESEL_GRC, DIESEL_LIMITS, DIESEL_OUTPUT_LIMIT, LIMIT_TYPES,
                         Backlash, ClipForm, Deadband, EnergyLimit, LimitElement, LimitError, RateLimit, Saturation,
                         limit_type, register_limit)
from controllers.limited import element_step

BAD = [
    (Saturation, ("u", 0.5, -0.5), "lower=0.5 > upper=-0.5"),
    (Saturation, ("u", 0.1, 0.5), "excludes the operating point 0"),
    (Saturation, ("u", -0.5, -0.1), "excludes the operating point 0"),
    (Saturation, ("u", math.nan, 1.0), "lower=nan must be a number"),
    (Saturation, ("u", "a", 1.0), "lower='a' must be a number"),
    (Saturation, ("", -1.0, 1.0), "signal='' must be a non-empty"),
    (RateLimit, ("dP_DG", -0.1), "rate=-0.1 must be > 0"),
    (RateLimit, ("dP_DG", 0.0), "rate=0.0 must be > 0"),
    (RateLimit, ("dP_DG", True), "rate=True must be a number"),
    (Deadband, ("df_gov", -0.036), "width=-0.036 must be >= 0"),
    (Deadband, ("df_gov", math.inf), "width=inf must be >= 0 and finite"),
    (Backlash, ("x_gov", -0.01), "width=-0.01 must be >= 0"),
    (EnergyLimit, ("P_bat", 1.0, -1.0), "lower=1.0 > upper=-1.0"),
    (EnergyLimit, ("P_bat", 0.5, 1.0), "excludes the operating point 0"),
    (RateLimit, (3, 1.0), "signal=3 must be a non-empty"),
]


@pytest.mark.parametrize("cls, args, message", BAD)
def test_bad_values_are_named(cls, args, message):
    with pytest.raises(LimitError, match=message.replace("[", r"\[").replace("(", r"\(")):
        cls(*args)


def _run(form: ClipForm, xs) -> list[float]:
    s, out = 0.0, []
    for x in xs:
        y, s, _ = element_step(form, float(x), s)
        out.append(y)
    return out


def test_laws_on_hand_computed_samples():
    # Each expected sequence is worked out by hand from the element's definition.
    assert _run(Saturation("u", -0.2, 0.3).clip_form(0.1), [0.1, 0.5, -0.7]) == [0.1, 0.3, -0.2]
    # rate 1 p.u./s at dt = 0.1 s: at most 0.1 per sample
    assert _run(RateLimit("u", 1.0).clip_form(0.1), [0.05, 1.0, 1.0, 0.0]) == pytest.approx([0.05, 0.15, 0.25, 0.15])
    # width 0.2: zero within ±0.1, shifted by 0.1 outside
    assert _run(Deadband("u", 0.2).clip_form(0.1), [0.05, 0.3, -0.25]) == pytest.approx([0.0, 0.2, -0.15])
    # play 0.2: the output holds until the input moves 0.1 away from it
    assert _run(Backlash("u", 0.2).clip_form(0.1), [0.05, 0.3, 0.25, 0.0]) == pytest.approx([0.0, 0.2, 0.2, 0.1])
    # energy in [-0.1, 0.25] p.u.·s at dt = 0.1 s: 1 p.u. for two samples (0.2), then only 0.05 left
    assert _run(EnergyLimit("P", -0.1, 0.25).clip_form(0.1), [1.0, 1.0, 1.0, 1.0]) == pytest.approx(
        [1.0, 1.0, 0.5, 0.0])


@pytest.mark.parametrize("element", [Saturation("u", -math.inf, math.inf), RateLimit("u", math.inf),
                                     Deadband("u", 0.0), Backlash("u", 0.0),
                                     EnergyLimit("u", -math.inf, math.inf)])
def test_wide_elements_are_the_identity_bit_for_bit(element):
    form = element.clip_form(1e-3)
    assert form.inactive
    xs = np.random.default_rng(3).standard_normal(50) * 10.0 ** np.arange(-25, 25)
    assert _run(form, xs) == list(xs)  # exact: min/max with ±inf, and x − 0.0, return x itself


def test_registry_and_presets():
    assert set(LIMIT_TYPES) == {"saturation", "rate_limit", "deadband", "backlash", "energy_limit"}
    assert limit_type("deadband") is Deadband
    with pytest.raises(LimitError, match="limit type='dead' is not one of"):
        limit_type("dead")
    # ±0.036 Hz (NERC BAL-001-TRE-1) is a full width of 0.072 Hz
    assert DIESEL_GOVERNOR_DEADBAND.width == pytest.approx(2 * 0.036, rel=1e-15)
    assert DIESEL_LIMITS == (DIESEL_GOVERNOR_DEADBAND, DIESEL_GRC, DIESEL_OUTPUT_LIMIT)


@dataclass(frozen=True, slots=True)
class DeadZoneSaturation(LimitElement):
    """A test-local element: y = clip(x, 0, upper) (a unidirectional output), one class."""

    signal: str
    upper: float
    kind: ClassVar[str] = "one_sided"

    def clip_form(self, dt: float) -> ClipForm:
        return ClipForm(0.0, self.upper)


def test_new_element_is_one_class_and_a_registration():
    register_limit(DeadZoneSaturation)
    try:
        assert limit_type("one_sided") is DeadZoneSaturation
        assert _run(DeadZoneSaturation("u", 0.5).clip_form(0.1), [-1.0, 0.2, 0.9]) == [0.0, 0.2, 0.5]
        with pytest.raises(LimitError, match="kind='saturation' is already Saturation"):
            register_limit(type("Other", (Saturation,), {"__slots__": ()}))
    finally:
        del LIMIT_TYPES["one_sided"]
