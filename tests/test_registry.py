"""plants.registry: the one register / look-up / list helper every table of named things uses."""

import pytest

from plants.registry import Registry


class _Err(ValueError):
    pass


def test_register_lookup_and_list_keep_registration_order():
    reg = Registry("plant type", _Err)
    a, b = object(), object()
    assert reg.register("lfc", a) is a and reg.register("avr", b) is b
    assert reg.lookup("avr") is b and reg.names() == ("lfc", "avr") and dict(reg) == {"lfc": a, "avr": b}


def test_second_registration_and_unknown_name_raise_the_registrys_error_with_a_hint():
    reg = Registry("controller type", _Err)
    reg.register("integral", 1)
    with pytest.raises(_Err, match=r"^controller type='integral' is already registered$"):
        reg.register("integral", 2)
    with pytest.raises(_Err, match=r"^controller type='integal': not one of integral; did you mean 'integral'\?$"):
        reg.lookup("integal")
    # Nothing close: the choices only.
    with pytest.raises(_Err, match=r"^controller type='zzz': not one of integral$"):
        reg.lookup("zzz")
    assert reg["integral"] == 1


@pytest.mark.parametrize("what, error, exc", [("", KeyError, ValueError), (3, KeyError, ValueError),
                                              ("kind", "KeyError", TypeError), ("kind", int, TypeError)])
def test_bad_constructor_arguments_are_refused(what, error, exc):
    with pytest.raises(exc):
        Registry(what, error)


@pytest.mark.parametrize("name", ["", None, 3])
def test_a_name_must_be_a_non_empty_string(name):
    with pytest.raises(_Err, match="non-empty string"):
        Registry("objective", _Err).register(name, 1)
