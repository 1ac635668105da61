"""Hypothesis profiles ``dev`` (default, fast) and ``ci`` (deeper, deterministic), chosen by
HYPOTHESIS_PROFILE; defined in ``worstcase._profiles`` so that users' suites load the same ones
(``worstcase.strategies.load_profile``). Tests that fix their own ``max_examples`` keep it
under either profile.

The test process runs BLAS with the campaigns' thread count (:mod:`campaigns.threads`), so a
test that compares its own numbers with a worker's compares the same kernels on any CPU and
whatever ``OPENBLAS_NUM_THREADS`` is exported. The environment is left as exported: a test
that starts ``wc-campaign`` starts it as a user's shell would, and the command pins itself.

``./scripts/test`` runs pytest-xdist with ``--dist loadgroup``: every test without an
``xdist_group`` mark is put in its file's group here, so a file's tests run on one worker and
its module fixtures are built once (what ``--dist loadfile`` does). A file whose cases are
independent and long (``tests/test_shipped_campaigns.py``: one group per campaign) marks its
own groups, and those spread over the workers.
"""

import pytest

from campaigns.threads import pin_blas_threads
from worstcase.strategies import load_profile

pin_blas_threads(environment=False)
load_profile()


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))
