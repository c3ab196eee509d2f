"""Shared pytest configuration.

Property tests run derandomized by default, so a test run (and CI) is reproducible: the same
examples every time. ``HYPOTHESIS_PROFILE=explore`` draws fresh random examples (and more of them)
to hunt for new counterexamples; add any it finds as an ``@example`` to the test.
"""
from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("default", derandomize=True)
settings.register_profile("explore", derandomize=False, max_examples=1000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
