"""The project folder (FORMAT.md): read it into a Block, write a Block back, and the result files.

* :func:`load_project` (``reader.py``) -- project.toml (``tomlconfig.py``) and the three CSVs (``csvtable.py``)
  -> :class:`iso.project.block.Block` in the local frame; every violation an InputError naming file, line and column.
* :func:`write_project` (``writer.py``) -- the inverse, in the configured CRSs and attitude convention.
* ``results.py`` -- calibration.json, eo.csv, check_points.csv.
"""

from iso.project.reader import load_project
from iso.project.results import (Calibration, read_calibration, write_calibration, write_check_points_csv,
                                 write_eo_csv)
from iso.project.writer import write_project

__all__ = ["Calibration", "load_project", "read_calibration", "write_calibration", "write_check_points_csv",
           "write_eo_csv", "write_project"]
