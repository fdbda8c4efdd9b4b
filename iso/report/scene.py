"""3D view of a result: PLY files written with open3d (imported only here), for MeshLab, CloudCompare, open3d.

All coordinates are in the block's local frame (ENU at the project origin, metres, float64), so that the files
line up with each other; the origin is written in ``scene.txt`` beside them.

* ``cameras.ply`` -- every image with an EO as a frustum (line set): the perspective centre joined to the four
  image corners at ``frustum_depth_m`` along the viewing direction, the image rim, and a small triangle above
  the top edge (which way the image top points). Yellow; images without an EO are left out (listed in scene.txt).
* ``gcps.ply`` -- surveyed GCPs (red points). ``check_points.ply`` -- surveyed check points (blue points).
* ``check_errors.ply`` -- per measured check point a line from the surveyed to the measured position, scaled by
  ``error_scale`` (written in scene.txt) so that metre errors show at block scale; the colour goes from green
  (smallest error) to red (largest).
* ``tie_points.ply`` -- tie points (grey points), as given (an adjustment's) or intersected from the EO.

A file that would be empty (no GCPs, no tie points) is not written (open3d cannot write an empty PLY); scene.txt
lists it under ``not_written_empty``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Default frustum depth, as a fraction of the cameras' median height above the surveyed points.
FRUSTUM_FRACTION = 0.2
#: Default error scale: the largest check-point error is drawn as this fraction of the block's extent.
ERROR_FRACTION = 0.05
COLOURS = {"camera": (0.95, 0.8, 0.1), "gcp": (0.9, 0.1, 0.1), "check": (0.1, 0.3, 0.95), "tie": (0.55, 0.55, 0.55)}


def frustum_lines(camera, R_c2l, C_l, depth_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (N*8, 3) and line indices (N*11, 2) of N camera frusta (see the module docstring)."""
    R = np.reshape(R_c2l, (-1, 3, 3))
    C = np.reshape(C_l, (-1, 3))
    w, h = camera.width_px, camera.height_px
    corners_px = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
    top_px = np.array([[0.3 * w, -0.5], [0.7 * w, -0.5], [0.5 * w, -0.25 * h]])
    # photogrammetric camera frame: x right, y up, looking along -z; depth d -> point d * (x/f, y/f, -1)
    uv = np.vstack([corners_px, top_px])
    xy = np.column_stack([(uv[:, 0] - camera.cx_px), -(uv[:, 1] - camera.cy_px)]) / camera.focal_px
    local = depth_m * np.column_stack([xy, -np.ones(len(xy))])  # (7, 3), ideal (undistorted) directions
    verts, lines = [], []
    base_lines = np.array([[0, 1], [0, 2], [0, 3], [0, 4], [1, 2], [2, 3], [3, 4], [4, 1], [5, 6], [6, 7], [7, 5]])
    for i in range(len(R)):
        verts.append(C[i])
        verts.extend(C[i] + local @ R[i].T)
        lines.append(base_lines + 8 * i)
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 2), dtype=np.int64)
    return np.array(verts), np.vstack(lines)


def intersect_tie_points(block, eo, *, min_rays: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Tie points by the unweighted least-squares intersection of their rays (vectorised, no covariance):
    ``(ids (P,), xyz_l (P, 3))`` of the tie points with at least ``min_rays`` rays from images with an EO."""
    obs = block.observations
    ties = set(block.tie_point_ids().tolist())
    keep = np.array([p in ties for p in obs.point_id.tolist()], dtype=bool) & eo.valid[obs.image_index]
    rows = np.flatnonzero(keep)
    if rows.size == 0:
        return np.zeros(0, dtype=object), np.zeros((0, 3))
    ids, which = np.unique(obs.point_id[rows].astype(str), return_inverse=True)
    img = obs.image_index[rows]
    d = np.empty((len(rows), 3))
    cams = block.config.cameras
    for c in np.unique(block.images.camera[img]):
        sel = np.flatnonzero(block.images.camera[img] == c)
        cam = cams[c]
        xn = cam.undistort_normalized((obs.uv_px[rows[sel]] - [cam.cx_px, cam.cy_px]) / cam.focal_px)
        d_c = np.column_stack([xn[:, 0], -xn[:, 1], -np.ones(len(sel))])
        d[sel] = np.einsum("nij,nj->ni", eo.R_c2l[img[sel]], d_c)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    P = np.eye(3) - d[:, :, None] * d[:, None, :]
    A = np.zeros((len(ids), 3, 3))
    b = np.zeros((len(ids), 3))
    np.add.at(A, which, P)
    np.add.at(b, which, np.einsum("nij,nj->ni", P, eo.C_l[img]))
    count = np.bincount(which, minlength=len(ids))
    ok = (count >= min_rays) & (np.linalg.cond(A) < 1e10)
    X = np.linalg.solve(A[ok], b[ok][:, :, None])[:, :, 0]
    return ids[ok].astype(object), X


def _point_cloud(o3d, xyz, colour):
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(np.reshape(np.asarray(xyz, dtype=float), (-1, 3)))
    pc.colors = o3d.utility.Vector3dVector(np.tile(colour, (len(pc.points), 1)))
    return pc


def _line_set(o3d, verts, lines, colours):
    ls = o3d.geometry.LineSet()
    ls.points = o3d.utility.Vector3dVector(np.reshape(np.asarray(verts, dtype=float), (-1, 3)))
    ls.lines = o3d.utility.Vector2iVector(np.reshape(np.asarray(lines, dtype=np.int32), (-1, 2)))
    ls.colors = o3d.utility.Vector3dVector(np.reshape(np.asarray(colours, dtype=float), (-1, 3)))
    return ls


def export_ply(out_dir, block, eo, *, measured=None, tie_points_l=None, frustum_depth_m: float | None = None,
               error_scale: float | None = None) -> dict[str, Path]:
    """Write the PLY files of the module docstring into ``out_dir``. ``measured``: measured check points
    (:class:`iso.georef.checkpoints.MeasuredPoints`) for the error vectors; ``tie_points_l`` (P, 3), None = intersect
    them from the EO. Returns {name: path} (name: cameras, gcps, check_points, check_errors, tie_points, scene;
    only those written)."""
    import open3d as o3d

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pts = block.points
    paths: dict[str, Path] = {}
    valid = np.flatnonzero(eo.valid)
    ground = float(np.mean(pts.xyz_l[:, 2])) if len(pts) else 0.0
    if frustum_depth_m is None:
        frustum_depth_m = FRUSTUM_FRACTION * max(float(np.median(eo.C_l[valid, 2])) - ground, 1.0) if valid.size \
            else 1.0
    verts, lines = [], []
    for c, cam in enumerate(block.config.cameras):
        sel = valid[block.images.camera[valid] == c]
        v, ln = frustum_lines(cam, eo.R_c2l[sel], eo.C_l[sel], frustum_depth_m)
        lines.append(ln + sum(len(x) for x in verts))
        verts.append(v)
    V, L = np.vstack(verts), np.vstack(lines)
    empty: list[str] = []
    _write(o3d.io.write_line_set, out / "cameras.ply", _line_set(o3d, V, L, np.tile(COLOURS["camera"], (len(L), 1))),
           "cameras", paths, empty)
    for role, name in (("gcp", "gcps"), ("check", "check_points")):
        _write(o3d.io.write_point_cloud, out / f"{name}.ply",
               _point_cloud(o3d, pts.xyz_l[pts.mask(role)], COLOURS[role]), name, paths, empty)
    scale_used = None
    if measured is not None and len(measured):
        index = {p: k for k, p in enumerate(pts.ids.tolist())}
        S = pts.xyz_l[[index[p] for p in measured.ids.tolist()]]
        err = measured.xyz_l - S
        size = np.linalg.norm(err, axis=1)
        extent = float(np.max(np.ptp(eo.C_l[valid, :2], axis=0))) if valid.size else 1.0
        scale_used = error_scale if error_scale is not None else ERROR_FRACTION * extent / max(size.max(), 1e-9)
        t = (size - size.min()) / max(np.ptp(size), 1e-12)
        colours = np.column_stack([t, 1.0 - t, np.zeros_like(t)])
        Vs = np.vstack([S, S + scale_used * err])
        Ls = np.column_stack([np.arange(len(S)), len(S) + np.arange(len(S))])
        _write(o3d.io.write_line_set, out / "check_errors.ply", _line_set(o3d, Vs, Ls, colours), "check_errors",
               paths, empty)
    else:
        empty.append("check_errors")
    if tie_points_l is None:
        tie_points_l = intersect_tie_points(block, eo)[1]
    _write(o3d.io.write_point_cloud, out / "tie_points.ply", _point_cloud(o3d, tie_points_l, COLOURS["tie"]),
           "tie_points", paths, empty)
    paths["scene"] = out / "scene.txt"
    missing = [str(i) for i in eo.image_ids[~eo.valid]]
    paths["scene"].write_text(
        f"# iso 3D view of {block.config.name} ({eo.method})\n"
        f"frame = local ENU, origin lat {block.frame.lat0_deg:.9f} deg, lon {block.frame.lon0_deg:.9f} deg, "
        f"h {block.frame.h0_m:.4f} m (ellipsoidal)\n"
        f"frustum_depth_m = {frustum_depth_m:.6g}\n"
        f"error_scale = {'none' if scale_used is None else f'{scale_used:.6g}'}\n"
        f"images_without_eo = {', '.join(missing) if missing else 'none'}\n"
        f"not_written_empty = {', '.join(empty) if empty else 'none'}\n", encoding="utf-8")
    return paths


def _write(fn, path: Path, geometry, name: str, paths: dict, empty: list) -> None:
    """Write one geometry (binary PLY); an empty one is not written (open3d refuses) but listed in ``empty``."""
    from iso.errors import IsoError

    if len(geometry.points) == 0:
        empty.append(name)
        return
    if not fn(str(path), geometry, write_ascii=False):
        raise IsoError(f"open3d could not write {path}")
    paths[name] = path
