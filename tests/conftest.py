"""Hypothesis profiles: ``dev`` (default, fast) and ``ci`` (deeper), chosen by HYPOTHESIS_PROFILE.

``HYPOTHESIS_PROFILE=ci ./scripts/test`` runs the deeper profile. Tests that fix their own
``max_examples`` keep it under either profile.

``dev`` draws new random examples on every run and keeps the failing ones in ``.hypothesis/``
(git-ignored), so a counterexample replays first next time. ``ci`` is five times deeper and
derandomized: the same examples on every run (no flaky CI), no database, and the
reproduction blob of any failure is printed.
"""

import os

from hypothesis import settings

settings.register_profile("dev", max_examples=20, print_blob=True)
settings.register_profile("ci", max_examples=100, derandomize=True, database=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "dev"))
