"""Direct georeferencing and check points: a calibration applied to a flight, and what it gives on the ground.

* :mod:`~iso.georef.georef` -- :func:`georeference`: EO of every image from the GNSS/INS and a calibration, with
  the covariance propagated (the calibration's errors shared by all images, the INS-bias kernel between them);
* :mod:`~iso.georef.intersect` -- multi-ray intersection of points with covariance;
* :mod:`~iso.georef.dem` -- a DEM and monoplotting on it;
* :mod:`~iso.georef.checkpoints` -- check points measured against their surveyed coordinates.

May import: :mod:`iso.direct`, :mod:`iso.adjust` (the calibrations they make), :mod:`iso.project`,
:mod:`iso.geometry` and the root modules (docs/DESIGN.md "The stage map").
"""

from iso.georef.georef import EO, AttitudeBias, angles_in_crs, calibration_from_mount, eo_table, georeference, write_eo

__all__ = ["EO", "AttitudeBias", "angles_in_crs", "calibration_from_mount", "eo_table", "georeference", "write_eo"]
