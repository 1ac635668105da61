"""campaigns.old_paths: the flat module paths still import for one release, warning, as the same module."""

import importlib
import sys

import pytest

from campaigns.old_paths import OLD_PATHS


@pytest.mark.parametrize("old, new", sorted(OLD_PATHS.items()))
def test_an_old_path_warns_and_is_the_new_module(old, new):
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=f"{old} is deprecated: import {new}"):
        module = importlib.import_module(old)
    # The same object: a class imported by either path is one class (isinstance, pickling).
    assert module is importlib.import_module(new)


def test_names_import_through_an_old_path():
    from campaigns.spec.sources import StepSource

    sys.modules.pop("campaigns.sources", None)
    with pytest.warns(DeprecationWarning):
        from campaigns.sources import StepSource as old
    assert old is StepSource
