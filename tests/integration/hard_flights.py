"""The flights unlike the presets of the convergence tests: :mod:`iso.simulate.hard` (one recipe, shared with
scripts/monte_carlo.py)."""

from iso.simulate.hard import (BORESIGHT_MAX_DEG, GRADES, LEVER_ARM_ERROR_MAX_M, LEVER_ARM_SIGMA_M,  # noqa: F401
                               SITES, hard_flight, hard_settings)
