"""The flight simulator: calibration and production flights with known truth (issue 3).

``simulate(settings, seed)`` makes a :class:`SimulatedFlight` (a :class:`iso.project.block.Block` as the sensors
reported
it, plus its :class:`Truth`); ``write_flight(folder, flight)`` writes it as a project folder with ``truth/``.
Settings come from a preset (:mod:`iso.simulate.presets`) changed by dotted keys
(:func:`iso.simulate.overrides.apply_overrides`). A multi-camera rig (``rig.*``, the ``oblique-rig`` preset) gives
one images row per (exposure, camera), with one GNSS/INS record per exposure.

Owns the simulated flights and their truth; may import only :mod:`iso.geometry`, :mod:`iso.project` and the root
modules (:mod:`iso.errors`, :mod:`iso.textio`, :mod:`iso.progress`) (docs/DESIGN.md, "The stage map").
"""

from iso.simulate.flight import CameraTruth, SimulatedFlight, Truth, simulate
from iso.simulate.overrides import apply_overrides
from iso.simulate.presets import PRESETS, preset
from iso.simulate.settings import Settings
from iso.simulate.truth import read_camera_truth, write_flight, write_truth

__all__ = ["PRESETS", "CameraTruth", "Settings", "SimulatedFlight", "Truth", "apply_overrides", "preset",
           "read_camera_truth", "simulate", "write_flight", "write_truth"]
