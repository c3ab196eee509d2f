"""Verification of a QFT design (transitional: the orchestrator moves here from ``_legacy``)."""
from __future__ import annotations

from ._legacy import (NominalMargins, SpecCheck, Verification, _sampling_options, log_grid,  # noqa: F401
                      verify)
from .stability import closed_loop_poles, family_stability, pade_coefficients  # noqa: F401

__all__ = ["verify", "Verification", "SpecCheck", "NominalMargins", "closed_loop_poles", "pade_coefficients",
           "log_grid", "family_stability"]
