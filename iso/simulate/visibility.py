"""Which images see which ground points, and where: the simulated measurements before noise.

A point is measured in an image when it lies in front of the camera and its projection (with distortion, by
:meth:`iso.geometry.camera.Camera.project`) falls at least ``margin_px`` inside the image edge. Its ideal
(distortion-free)
projection must also lie within :data:`IDEAL_LIMIT` image half-sizes of the centre, so that a polynomial lens
model far outside its field of view cannot fold a distant point back into the image. Occlusion by the terrain
is not modelled (gentle terrain seen from above).

The work is vectorised: footprints bound each image on the ground; a grid index over the points finds the
candidates of each image (a loop over images, not observations); all candidate pairs of a chunk of images are
turned into camera axes and projected in one call.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from iso.geometry.camera import Camera
from iso.errors import NumericalError

#: Ideal projections farther than this many image half-sizes from the principal point are not measured.
IDEAL_LIMIT = 1.5
#: Footprint boxes are padded by this fraction of their size (the boundary between the sampled pixels bulges).
FOOTPRINT_PAD = 0.05
#: Images projected per call (bounds the memory of per-pair rotations).
CHUNK_IMAGES = 256
_EYE, _ZERO = np.eye(3), np.zeros(3)


def boundary_pixels(camera: Camera, per_edge: int = 3) -> np.ndarray:
    """Pixels along the image border (corners included), (4 (per_edge - 1), 2)."""
    w, h = camera.width_px - 0.5, camera.height_px - 0.5
    t = np.linspace(0.0, 1.0, per_edge)[:-1]
    top = np.column_stack([-0.5 + t * (w + 0.5), np.full_like(t, -0.5)])
    right = np.column_stack([np.full_like(t, w), -0.5 + t * (h + 0.5)])
    bottom = np.column_stack([w - t * (w + 0.5), np.full_like(t, h)])
    left = np.column_stack([np.full_like(t, -0.5), h - t * (h + 0.5)])
    return np.vstack([top, right, bottom, left])


def footprint_bounds_xy(camera: Camera, R_c2l: np.ndarray, C_l: np.ndarray, z_min: float, z_max: float) -> np.ndarray:
    """Per image, a box (x_min, y_min, x_max, y_max) in l holding all it sees between heights z_min and z_max."""
    d_c = camera.ray_l_from_pixel(np.eye(3), boundary_pixels(camera))  # viewing directions in camera axes
    d_l = np.einsum("nij,kj->nki", R_c2l, d_c)
    if np.any(d_l[..., 2] >= -1e-3):
        raise NumericalError("an image border looks at or above the horizon; the simulator needs every image border "
                             "to look down (a smaller oblique tilt or a longer lens)")
    xy = []
    for z in (z_min, z_max):
        t = (z - C_l[:, None, 2]) / d_l[..., 2]
        xy.append(C_l[:, None, :2] + t[..., None] * d_l[..., :2])
    xy = np.concatenate(xy, axis=1)
    lo, hi = xy.min(axis=1), xy.max(axis=1)
    pad = FOOTPRINT_PAD * (hi - lo)
    return np.column_stack([lo - pad, hi + pad])


class _GridIndex:
    """Points bucketed on a square grid of horizontal cells, sorted by (column, row) for box queries."""

    def __init__(self, xy: np.ndarray, cell_m: float):
        self.cell = cell_m
        self.origin = xy.min(axis=0) if len(xy) else np.zeros(2)
        ij = np.floor((xy - self.origin) / cell_m).astype(np.int64)
        self.n_rows = int(ij[:, 1].max()) + 1 if len(xy) else 1
        self.n_cols = int(ij[:, 0].max()) + 1 if len(xy) else 1
        keys = ij[:, 0] * self.n_rows + ij[:, 1]
        self.order = np.argsort(keys, kind="stable")
        self.keys = keys[self.order]

    def query(self, box) -> np.ndarray:
        """Indices of the points in cells touching ``box`` = (x_min, y_min, x_max, y_max)."""
        lo = np.floor((np.asarray(box[:2]) - self.origin) / self.cell).astype(np.int64)
        hi = np.floor((np.asarray(box[2:]) - self.origin) / self.cell).astype(np.int64)
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, [self.n_cols - 1, self.n_rows - 1])
        if np.any(hi < lo):
            return np.zeros(0, dtype=np.int64)
        cols = np.arange(lo[0], hi[0] + 1)
        start = np.searchsorted(self.keys, cols * self.n_rows + lo[1], side="left")
        stop = np.searchsorted(self.keys, cols * self.n_rows + hi[1], side="right")
        return np.concatenate([self.order[a:b] for a, b in zip(start, stop)])


def measured_pairs(camera: Camera, R_c2l: np.ndarray, C_l: np.ndarray, X_l: np.ndarray, bounds_xy: np.ndarray,
                   margin_px: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All (image, point) pairs measured, with their true (distorted, noise-free) pixels.

    Returns ``(image_index (M,), point_index (M,), uv_px (M, 2))`` sorted by image, then point.
    """
    n_img = len(C_l)
    if len(X_l) == 0 or n_img == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2))
    size = np.median(bounds_xy[:, 2:] - bounds_xy[:, :2], axis=0)
    index = _GridIndex(X_l[:, :2], max(float(size.min()) / 4.0, 1e-3))
    ideal = dataclasses.replace(camera, k1=0.0, k2=0.0, k3=0.0, p1=0.0, p2=0.0)
    half = np.array([camera.width_px, camera.height_px]) / 2.0
    centre = np.array([camera.cx_px, camera.cy_px])
    out_i, out_p, out_uv = [], [], []
    for first in range(0, n_img, CHUNK_IMAGES):
        images = range(first, min(first + CHUNK_IMAGES, n_img))
        cand = [index.query(bounds_xy[i]) for i in images]
        img = np.repeat(np.arange(first, first + len(cand)), [len(c) for c in cand])
        pts = np.concatenate(cand)
        if len(pts) == 0:
            continue
        # Points in camera axes, d = R_c2l^T (X - C); then the camera projects them from the identity pose.
        d_c = np.einsum("nji,nj->ni", R_c2l[img], X_l[pts] - C_l[img])
        uv, in_front = camera.project(_EYE, _ZERO, d_c)
        uv_ideal, _ = ideal.project(_EYE, _ZERO, d_c)
        with np.errstate(invalid="ignore"):
            near = np.all(np.abs(uv_ideal - centre) <= IDEAL_LIMIT * half, axis=1)
        keep = in_front & near & camera.contains(uv, margin_px)
        out_i.append(img[keep])
        out_p.append(pts[keep])
        out_uv.append(uv[keep])
    if not out_i:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2))
    img, pts, uv = np.concatenate(out_i), np.concatenate(out_p), np.concatenate(out_uv)
    order = np.lexsort((pts, img))
    return img[order], pts[order], uv[order]
