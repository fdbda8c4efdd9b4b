"""iso: GNSS/INS-assisted aerial photogrammetry on GTSAM.

Boresight calibration, attitude correction and integrated sensor orientation. ``import iso`` stays light: heavy
optional dependencies (open3d, matplotlib) are imported only where they are used.

The package is laid out by pipeline stage (docs/DESIGN.md, "The stage map"): :mod:`iso.geometry`,
:mod:`iso.project`, :mod:`iso.direct`, :mod:`iso.adjust`, :mod:`iso.georef`, :mod:`iso.simulate`,
:mod:`iso.methods`, :mod:`iso.compare`, :mod:`iso.report`, :mod:`iso.importers`, :mod:`iso.commands`. The flat
module names of release 0.1 (``iso.rotations``, ``iso.camera``, ``iso.block``, ...) still import, with a
DeprecationWarning, for this release (:data:`MOVED`).
"""

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

from iso.errors import InputError, IsoError, NumericalError

__version__ = "0.2.0"

#: Modules of release 0.1 and where they live now. ``import iso.rotations`` gives a module with the same objects
#: (a re-export) and a DeprecationWarning.
MOVED = {
    "iso.rotations": "iso.geometry.rotations", "iso.geodesy": "iso.geometry.geodesy",
    "iso.frames": "iso.geometry.frames", "iso.camera": "iso.geometry.camera", "iso.convert": "iso.geometry.convert",
    "iso.block": "iso.project.block", "iso.resection": "iso.direct.resection", "iso.gls": "iso.direct.gls",
    "iso.leverarm": "iso.direct.leverarm", "iso.insbias": "iso.direct.insbias", "iso.keys": "iso.adjust.keys",
    "iso.factors": "iso.adjust.factors", "iso.factors_ins": "iso.adjust.factors_ins",
    "iso.intersect": "iso.georef.intersect", "iso.dem": "iso.georef.dem", "iso.checkpoints": "iso.georef.checkpoints",
    "iso.export": "iso.report.scene",
}


class _Moved(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds the old names of :data:`MOVED` and loads each as a module re-exporting its new home's names."""

    def find_spec(self, name, path=None, target=None):
        return importlib.util.spec_from_loader(name, self) if name in MOVED else None

    def create_module(self, spec):
        return None

    def exec_module(self, module):
        new = MOVED[module.__name__]
        warnings.warn(f"{module.__name__} is now {new}; the old name goes in the next release", DeprecationWarning,
                      stacklevel=2)
        real = importlib.import_module(new)
        module.__dict__.update({k: v for k, v in vars(real).items() if not k.startswith("__")})


if not any(isinstance(f, _Moved) for f in sys.meta_path):
    sys.meta_path.append(_Moved())

__all__ = ["MOVED", "InputError", "IsoError", "NumericalError", "__version__"]
