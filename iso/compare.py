"""The method comparison (the paper's experiment, extended): the same check points, four ways to orient the images.

Owns the comparison (:func:`compare_methods`), a simulated project's truth (:func:`read_truth`) and the evaluation
of an EO on the check points (:func:`evaluate_calibration`, :func:`measure_check_points`, :func:`attitude_error_deg`).
Calibrates through :mod:`iso.methods`; may import it and the stages below it, never :mod:`iso.report` or
:mod:`iso.commands` (docs/DESIGN.md, "The stage map").

On the evaluation flight (the production project if one is given, else the calibration project itself):

* ``raw``        -- direct georeferencing with the project's a priori mount (boresight and lever arm): the
  GNSS/INS as recorded;
* ``direct``     -- direct georeferencing with the boresight of the two-step direct method (the paper's: resection,
  then least squares; :class:`iso.methods.DirectMethod`) estimated on the calibration flight;
* ``iso``        -- direct georeferencing with the one-step ISO calibration (:class:`iso.methods.IsoMethod`);
* ``adjustment`` -- the integrated block adjustment of the evaluation flight itself (:func:`iso.adjust.adjust_block`:
  with its GCPs on the calibration flight; with the ISO calibration as prior and the tie points on a production
  flight, which has no GCPs);
* ``truth``      -- (simulated projects only) direct georeferencing with the true boresight and lever arm: the
  best any calibration can do with these GNSS/INS records.

Per method: the calibration (boresight +/- sigma), the check-point errors and statistics
(:mod:`iso.georef.checkpoints`), and the attitude error of every image against the reference (geodesic angle, and
per Euler angle in the paper's phi-omega-kappa in the output CRS, as its Figures 3-5). The reference is the truth
for a simulated project (``truth/images.csv``), else the block adjustment. A method that fails is reported with its
reason, and the others still run. A project without check points is an InputError: there would be nothing to compare.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iso.errors import InputError, IsoError
from iso.methods import METHODS as CALIBRATION_METHODS
from iso.methods import calibration_from_direct  # its home is iso.methods; re-exported under its old name

__all__ = ["LABELS", "METHODS", "Comparison", "Evaluation", "TruthRecord", "as_calibration", "attitude_error_deg",
           "calibration_from_direct", "compare_methods", "eo_from_adjustment", "evaluate_calibration",
           "measure_check_points", "read_truth"]

#: The rows of a comparison, in order ('direct' and 'iso' are the calibration methods of :mod:`iso.methods`).
METHODS = ("raw", "direct", "iso", "adjustment", "truth")
LABELS = {"raw": "raw GNSS/INS (a priori mount)", "direct": CALIBRATION_METHODS["direct"].label,
          "iso": CALIBRATION_METHODS["iso"].label, "adjustment": "integrated block adjustment",
          "truth": "true boresight (simulation)"}


# ---------------------------------------------------------------------------------------------------- truth
@dataclass(frozen=True)
class TruthRecord:
    """A simulated project's truth/ (FORMAT.md): boresight (paper deg), lever arm (body, m) and per image (in
    block order) the true camera ``R_c2l``, ``C_l``; ``bias_deg`` (N, 3) the true INS attitude bias if given."""

    boresight_deg: np.ndarray
    lever_arm_m: np.ndarray
    R_c2l: np.ndarray
    C_l: np.ndarray
    bias_deg: np.ndarray | None = None

    @classmethod
    def from_simulation(cls, flight) -> "TruthRecord":
        """The truth of an in-memory :class:`iso.simulate.SimulatedFlight` (what ``truth/`` would hold)."""
        t, mount = flight.truth, flight.settings.mount
        return cls(np.asarray(mount.boresight_deg, dtype=float), np.asarray(mount.lever_arm_m, dtype=float),
                   t.R_c2l, t.C_l, t.attitude.bias_deg)


def read_truth(folder, block) -> TruthRecord | None:
    """``folder/truth/`` of a simulated project, or None if there is none. Camera poses from ``truth/images.csv``
    (x, y, z and Western omega, phi, kappa in the output CRS and its axes at the centre)."""
    from iso.project.csvtable import read_csv_table
    from iso.geometry.rotations import rot_from_opk_deg

    tdir = Path(folder) / "truth"
    if not (tdir / "truth.toml").is_file() or not (tdir / "images.csv").is_file():
        return None
    try:
        doc = tomllib.loads((tdir / "truth.toml").read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"invalid TOML: {exc}", file=tdir / "truth.toml") from None
    for key in ("boresight_deg", "lever_arm_m"):
        if key not in doc:
            raise InputError("missing key", file=tdir / "truth.toml", column=key)
    bias_cols = ("bias_x_deg", "bias_y_deg", "bias_z_deg")
    others = ("time_s", "strip") + bias_cols + ("noise_x_deg", "noise_y_deg", "noise_z_deg", "gnss_e_m", "gnss_n_m",
                                                "gnss_u_m")
    table = read_csv_table(tdir / "images.csv", ("image", "x", "y", "z", "omega_deg", "phi_deg", "kappa_deg"),
                           others)
    ids = table.text("image").tolist()
    row = {i: k for k, i in enumerate(ids)}
    missing = [i for i in block.images.ids.tolist() if i not in row]
    if missing:
        raise InputError(f"truth/images.csv lacks image {missing[0]!r}", file=tdir / "images.csv")
    order = np.array([row[i] for i in block.images.ids.tolist()])
    xyz = np.column_stack([table.floats(c) for c in ("x", "y", "z")])[order]
    opk = np.column_stack([table.floats(c) for c in ("omega_deg", "phi_deg", "kappa_deg")])[order]
    crs = block.config.report_crs
    C_l = np.atleast_2d(block.frame.local_from_crs(crs, xyz))
    R_g2l = np.reshape(block.frame.R_crs2l(crs, xyz), (-1, 3, 3))
    R_c2l = R_g2l @ rot_from_opk_deg(*opk.T)
    bias = None
    if all(table.has(c) for c in bias_cols):
        bias = np.column_stack([table.floats(c) for c in bias_cols])[order]
    return TruthRecord(np.asarray(doc["boresight_deg"], dtype=float), np.asarray(doc["lever_arm_m"], dtype=float),
                       R_c2l, C_l, bias)


# -------------------------------------------------------------------------------------------------- results
@dataclass
class Evaluation:
    """One method of the comparison, evaluated on the check points: its calibration, EO, check-point errors and
    per-image attitude error against the reference; ``adjustment`` / ``calibration_result``: the adjustment behind
    it (of the evaluation flight / of the calibration flight), if any. ``failure`` is the reason when it could not
    run (everything else None)."""

    name: str
    label: str
    calibration: object | None = None
    eo: object | None = None
    errors: object | None = None
    attitude_error_deg: np.ndarray | None = None
    adjustment: object | None = None
    calibration_result: object | None = None
    failure: str | None = None


@dataclass
class Comparison:
    """The whole comparison: the evaluation block, the reference and its name, the methods in order."""

    calibration_block: object
    block: object
    reference: str
    R_c2l_reference: np.ndarray | None
    methods: list[Evaluation] = field(default_factory=list)
    truth: TruthRecord | None = None
    notes: list[str] = field(default_factory=list)

    def method(self, name: str) -> Evaluation | None:
        return next((m for m in self.methods if m.name == name), None)

    def rmse_table(self) -> list[dict]:
        """Per method: name, label, RMSE east/north/up, horizontal, 3D, CE90, LE90, n (None where it failed)."""
        out = []
        for m in self.methods:
            s = m.errors.stats if m.errors is not None else {}
            out.append({"method": m.name, "label": m.label, "n": s.get("n"), "rmse_m": s.get("rmse_m"),
                        "rmse_horizontal_m": s.get("rmse_horizontal_m"), "rmse_3d_m": s.get("rmse_3d_m"),
                        "ce90_m": s.get("ce90_m"), "le90_m": s.get("le90_m"), "failure": m.failure})
        return out


# ------------------------------------------------------------------------------------------------ adapters
def as_calibration(obj):
    """A Calibration from what a calibration function returns (a Calibration, or a result carrying one)."""
    from iso.project.results import Calibration

    if isinstance(obj, Calibration):
        return obj
    for name in ("calibration", "to_calibration"):
        value = getattr(obj, name, None)
        if value is not None:
            value = value() if callable(value) else value
            if isinstance(value, Calibration):
                return value
    raise IsoError(f"cannot read a calibration from {type(obj).__name__}")


def eo_from_adjustment(block, result, method: str = "adjustment"):
    """The EO (:class:`iso.georef.EO`) of an :class:`iso.adjust.AdjustmentResult`: its poses with their marginal
    covariances (``pose_cov``, if computed; else zero). The adjustment's pose errors are treated as independent
    between images (their correlations are not kept by the result), which makes the check-point sigmas of this
    method optimistic where neighbouring images share a systematic error."""
    from iso.georef import EO

    R = np.asarray(result.R_c2l, dtype=float)
    C = np.asarray(result.C_l, dtype=float)
    if list(map(str, result.image_ids)) != list(map(str, block.images.ids)):
        raise IsoError("the adjustment's images are not the project's (order or ids differ)")
    valid = np.all(np.isfinite(R.reshape(len(R), -1)), axis=1) & np.all(np.isfinite(C), axis=1)
    cov = result.pose_cov if getattr(result, "pose_cov", None) is not None else np.zeros((len(R), 6, 6))
    R = np.where(valid[:, None, None], R, np.eye(3))
    C = np.where(valid[:, None], C, 0.0)
    return EO(method=method, image_ids=block.images.ids, R_c2l=R, C_l=C, cov_pose=np.nan_to_num(cov), valid=valid,
              extra={"pose_cov": getattr(result, "pose_cov", None) is not None})


# ----------------------------------------------------------------------------------------------- evaluation
def measure_check_points(block, eo, method: str, *, terrain=None):
    """The check-point errors (:class:`iso.georef.checkpoints.CheckPointErrors`) of ``eo`` on ``block``: every
    check point measured by multi-ray intersection (on ``terrain`` if seen by one image only), against its surveyed
    coordinates; None if the block has no check points."""
    from iso.georef.checkpoints import check_point_errors, measure_points

    if not np.any(block.points.mask("check")):
        return None
    return check_point_errors(block, measure_points(block, eo, terrain=terrain), method)


def attitude_error_deg(eo, R_c2l_reference, valid=None) -> np.ndarray:
    """(N,) geodesic angle (deg) between the reference attitude of every image (``R_c2l_reference`` (N, 3, 3),
    ``valid`` where it is known; default everywhere) and the EO's; NaN where either is missing."""
    from iso.geometry.rotations import geodesic_angle_deg

    err = np.full(len(eo), np.nan)
    ok = np.asarray(eo.valid, dtype=bool)
    if valid is not None:
        ok = np.asarray(valid, dtype=bool) & ok
    err[ok] = geodesic_angle_deg(np.asarray(R_c2l_reference)[ok], eo.R_c2l[ok])
    return err


def evaluate_calibration(block, calibration, name: str, label: str | None = None, *, terrain=None,
                         reference=None) -> Evaluation:
    """``calibration`` applied to ``block`` (:func:`iso.georef.georeference`, EO method ``name``) and evaluated:
    its check-point errors (None without check points) and, with ``reference`` = ``(R_c2l, valid)`` (``valid``
    None: every image), the attitude error of every image."""
    from iso.georef import georeference

    m = Evaluation(name, label if label is not None else LABELS.get(name, name), calibration=calibration)
    m.eo = georeference(block, calibration, method=name)
    m.errors = measure_check_points(block, m.eo, name, terrain=terrain)
    if reference is not None:
        m.attitude_error_deg = attitude_error_deg(m.eo, *reference)
    return m


# -------------------------------------------------------------------------------------------------- compare
def _evaluate(comp: Comparison, m: Evaluation, terrain) -> None:
    blk = comp.block
    m.errors = measure_check_points(blk, m.eo, m.name, terrain=terrain)
    if comp.R_c2l_reference is not None:
        m.attitude_error_deg = attitude_error_deg(m.eo, comp.R_c2l_reference)


def _run(comp: Comparison, name: str, fn, terrain, progress) -> Evaluation:
    m = Evaluation(name, LABELS[name])
    try:
        fn(m)
        _evaluate(comp, m, terrain)
    except IsoError as exc:
        m.failure = f"{type(exc).__name__}: {exc}"
        m.eo = m.errors = None
    comp.methods.append(m)
    progress.update(message=f"{name}{' failed' if m.failure else ''}")
    return m


def compare_methods(calibration_block, production_block=None, *, calibration_truth=None, production_truth=None,
                    options=None, terrain=None, methods=METHODS, quiet: bool = False) -> Comparison:
    """Run the comparison (module docstring). ``*_truth``: :class:`TruthRecord` of simulated projects (or None);
    ``options``: :class:`iso.adjust.options.AdjustOptions` for the ISO calibration and the adjustment;
    ``terrain``: a DEM or mesh for check points seen by one image only; ``methods``: a subset of :data:`METHODS`."""
    from iso.georef import calibration_from_mount, georeference
    from iso.progress import Progress
    from iso.project.results import Calibration

    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise InputError(f"unknown method {unknown[0]!r}; choose from {', '.join(METHODS)}")
    evaluation = production_block if production_block is not None else calibration_block
    truth = production_truth if production_block is not None else calibration_truth
    n_check = int(evaluation.points.mask("check").sum())
    if n_check == 0:
        where = evaluation.source or evaluation.config.name
        raise InputError(f"the project {where} has no check points (role 'check' in points.csv): there is nothing "
                         "to compare the methods on", file=None if evaluation.source is None
                         else Path(evaluation.source) / "points.csv")
    reference = "truth" if truth is not None else "adjustment"
    comp = Comparison(calibration_block, evaluation, reference, None if truth is None else truth.R_c2l, truth=truth)
    if options is None:
        from iso.adjust.options import AdjustOptions

        options = AdjustOptions(quiet=quiet)
    progress = Progress("iso compare", total=len(methods), quiet=quiet)
    order = [m for m in ("adjustment", "raw", "direct", "iso", "truth") if m in methods]
    iso_cal: list = []
    # On the calibration flight alone, the ISO calibration is also the 'adjustment' method: it needs pose sigmas.
    options_cal = options.with_(pose_sigmas=production_block is None and "adjustment" in methods)

    def raw(m):
        m.calibration = calibration_from_mount(evaluation, "a-priori")
        m.eo = georeference(evaluation, m.calibration, method="raw")

    def direct(m):
        m.calibration = CALIBRATION_METHODS["direct"].calibrate(calibration_block).calibration()
        m.eo = georeference(evaluation, m.calibration, method="direct")

    def iso_method(m):
        m.calibration = _iso_calibration(calibration_block, options_cal, iso_cal)
        if production_block is not None:  # else its adjustment is the 'adjustment' method's, reported there
            m.calibration_result = iso_cal[0].adjustment
        m.eo = georeference(evaluation, m.calibration, method="iso")

    def adjustment(m):
        from iso.adjust import adjust_block

        if production_block is None:  # the same adjustment as the ISO calibration: run it once
            _iso_calibration(calibration_block, options_cal, iso_cal)
            m.adjustment = iso_cal[0].adjustment
        else:
            cal = _iso_calibration(calibration_block, options_cal, iso_cal)
            m.adjustment = adjust_block(evaluation, calibration=cal, options=options.with_(pose_sigmas=True))
        m.eo = eo_from_adjustment(evaluation, m.adjustment)
        try:
            m.calibration = as_calibration(m.adjustment)
        except IsoError:
            m.calibration = None

    def truth_method(m):
        if truth is None:
            raise InputError("the evaluation project is not simulated (no truth/)")
        m.calibration = Calibration(method="truth", boresight_deg=truth.boresight_deg, boresight_cov_deg2=np.zeros(
            (3, 3)), lever_arm_m=truth.lever_arm_m, lever_arm_cov_m2=np.zeros((3, 3)), sigma0=0.0, n_images=0,
            converged=True)
        m.eo = georeference(evaluation, m.calibration, method="truth")

    fns = {"raw": raw, "direct": direct, "iso": iso_method, "adjustment": adjustment, "truth": truth_method}
    for name in order:
        m = _run(comp, name, fns[name], terrain, progress)
        if name == "adjustment" and reference == "adjustment":
            if m.failure is None:
                comp.R_c2l_reference = m.eo.R_c2l.copy()
                _evaluate(comp, m, terrain)
            else:
                comp.notes.append("no reference attitude: the block adjustment failed")
    comp.methods.sort(key=lambda m: METHODS.index(m.name))
    progress.close("done")
    return comp


def _iso_calibration(block, options, cache: list):
    """The ISO calibration of ``block`` (:class:`iso.methods.IsoMethod`), computed once per comparison (``cache``:
    [its :class:`iso.methods.MethodResult`]); a rig's has no one calibration (an InputError, each time)."""
    if not cache:
        cache.append(CALIBRATION_METHODS["iso"].calibrate(block, options))
    return cache[0].calibration()
