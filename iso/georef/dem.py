"""A terrain height grid (DEM) and the intersection of one viewing ray with it.

Used by the check-point measurement when only one image sees a point (:mod:`iso.georef.checkpoints`); the mesh variant
(open3d raycasting) is :func:`iso.georef.intersect.intersect_mesh`. The covariance of such a point is
:func:`iso.georef.intersect.terrain_point_cov`, which needs the surface normal this module returns.

A DEM is either in the local frame (x east, y north, z up, metres) or in a CRS (its x, y; ellipsoidal heights):
then every point of the ray is converted to the CRS with pyproj and compared with the grid there, so the
intersection is exact in that CRS (no flat-Earth approximation), to the bisection tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iso.errors import InputError, shown
from iso.textio import read_text

#: Samples per evaluation batch of the march along the ray.
_CHUNK = 256


@dataclass(frozen=True)
class DemGrid:
    """A regular height grid: node (row i, column j) at ``(x0 + j dx, y0 + i dy)`` has height ``heights[i, j]``
    (NaN = no data), bilinear between nodes. ``crs``: None for the local frame, else the CRS of x, y (heights
    ellipsoidal, m). ``sigma_height_m``: its height error, for the covariance of points measured on it."""

    x0: float
    y0: float
    dx: float
    dy: float
    heights: np.ndarray
    crs: str | None = None
    sigma_height_m: float = 0.0

    def __post_init__(self):
        H = np.array(self.heights, dtype=float)
        if H.ndim != 2 or min(H.shape) < 2:
            raise InputError(f"a DEM needs at least 2 x 2 nodes, got shape {H.shape}")
        for name in ("x0", "y0", "dx", "dy", "sigma_height_m"):
            v = float(getattr(self, name))
            if not np.isfinite(v):
                raise InputError(f"DEM {name} must be finite, got {v}")
            object.__setattr__(self, name, v)
        if self.dx == 0 or self.dy == 0 or self.sigma_height_m < 0:
            raise InputError("DEM spacing must be non-zero and its height sigma >= 0")
        H.setflags(write=False)
        object.__setattr__(self, "heights", H)

    @property
    def spacing_m(self) -> float:
        return min(abs(self.dx), abs(self.dy))

    def height_at(self, x, y) -> np.ndarray:
        """Bilinear height at grid coordinates (x, y); NaN outside the grid or next to a no-data node."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        ny, nx = self.heights.shape
        fj, fi = (x - self.x0) / self.dx, (y - self.y0) / self.dy
        inside = (fj >= 0) & (fj <= nx - 1) & (fi >= 0) & (fi <= ny - 1)
        j = np.clip(np.floor(np.where(inside, fj, 0.0)).astype(int), 0, nx - 2)
        i = np.clip(np.floor(np.where(inside, fi, 0.0)).astype(int), 0, ny - 2)
        tj, ti = fj - j, fi - i
        H = self.heights
        h = (1 - ti) * ((1 - tj) * H[i, j] + tj * H[i, j + 1]) + ti * ((1 - tj) * H[i + 1, j] + tj * H[i + 1, j + 1])
        return np.where(inside, h, np.nan)


#: The header keys of an ESRI ASCII grid (lower case; the file may write them in any case).
DEM_HEADER_KEYS = ("ncols", "nrows", "xllcorner", "yllcorner", "xllcenter", "yllcenter", "cellsize", "nodata_value")
#: Nodes a DEM may have along one axis (a 10 m grid over 10,000 km).
DEM_MAX_NODES = 1_000_000


def read_dem(path, *, crs: str | None = None, sigma_height_m: float = 0.0) -> DemGrid:
    """Read an ESRI ASCII grid: header ``ncols, nrows, xllcorner|xllcenter, yllcorner|yllcenter, cellsize,
    [NODATA_value]``, then the rows from north to south. Heights must be ellipsoidal; ``crs`` is the grid's CRS
    (None: the local frame).

    Checked (InputError naming the file, the line and the key): every header key known and given once, its value
    a finite number; ``ncols`` and ``nrows`` integers in [2, :data:`DEM_MAX_NODES`], ``cellsize`` > 0; exactly
    ``ncols x nrows`` finite heights (no-data nodes as ``NODATA_value``), not all of them no data.
    """
    path = Path(path)
    lines = read_text(path).splitlines()
    header: dict[str, float] = {}
    header_line: dict[str, int] = {}
    k = 0
    while k < len(lines) and lines[k].strip() and lines[k].split()[0][0].isalpha():
        key, *rest = lines[k].split()
        name = key.lower()
        if name not in DEM_HEADER_KEYS:
            raise InputError(f"unknown header key (an ESRI ASCII grid has {', '.join(DEM_HEADER_KEYS)})", file=path,
                             line=k + 1, column=key)
        if name in header:
            raise InputError(f"header key given twice (first on line {header_line[name]})", file=path, line=k + 1,
                             column=key)
        if len(rest) != 1:
            raise InputError(f"header line needs one value, got {shown(lines[k])}", file=path, line=k + 1)
        try:
            value = float(rest[0])
        except ValueError:
            raise InputError(f"not a number: {shown(rest[0])}", file=path, line=k + 1, column=key) from None
        if not np.isfinite(value):
            raise InputError(f"not a finite number: {shown(rest[0])}", file=path, line=k + 1, column=key)
        header[name], header_line[name] = value, k + 1
        k += 1
    for key in ("ncols", "nrows", "cellsize"):
        if key not in header:
            raise InputError("missing header key", file=path, column=key)
    for key in ("ncols", "nrows"):
        if not (header[key].is_integer() and 2 <= header[key] <= DEM_MAX_NODES):
            raise InputError(f"must be an integer in [2, {DEM_MAX_NODES}], got {header[key]:g}", file=path,
                             line=header_line[key], column=key)
    nx, ny, cell = int(header["ncols"]), int(header["nrows"]), header["cellsize"]
    if not cell > 0:
        raise InputError(f"must be > 0, got {cell:g}", file=path, line=header_line["cellsize"], column="cellsize")
    corner = "xllcorner" in header
    if corner == ("xllcenter" in header) or ("yllcorner" in header) != corner or ("yllcenter" in header) == corner:
        raise InputError("give xllcorner and yllcorner, or xllcenter and yllcenter", file=path)
    x0 = header["xllcorner"] + cell / 2 if corner else header["xllcenter"]
    y_low = header["yllcorner"] + cell / 2 if corner else header["yllcenter"]
    tokens = [line.split() for line in lines[k:]]
    try:
        values = np.array([t for row in tokens for t in row], dtype=float)
    except ValueError:
        for number, row in enumerate(tokens, start=k + 1):
            for t in row:
                try:
                    float(t)
                except ValueError:
                    raise InputError(f"grid value {shown(t)} is not a number", file=path, line=number) from None
        raise  # pragma: no cover  (numpy and float() disagree)
    if values.size != nx * ny:
        raise InputError(f"expected {nx} x {ny} = {nx * ny} values, got {values.size}", file=path, line=k + 1)
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.argmax(bad))
        line = k + 1 + int(np.searchsorted(np.cumsum([len(t) for t in tokens]), i, side="right"))
        raise InputError(f"grid value {values[i]!r} is not a finite height (give no-data nodes as NODATA_value)",
                         file=path, line=line)
    H = values.reshape(ny, nx)
    if "nodata_value" in header:
        H[H == header["nodata_value"]] = np.nan
        if np.isnan(H).all():
            raise InputError("every node is NODATA_value: the grid has no heights", file=path)
    # Row 0 of the file is the northernmost: y0 is its centre and rows go south (dy < 0).
    try:
        return DemGrid(x0, y_low + (ny - 1) * cell, cell, -cell, H, crs=crs, sigma_height_m=sigma_height_m)
    except InputError as err:
        raise InputError(err.message, file=path, column=err.column) from None


def _grid_coordinates(dem: DemGrid, frame, xyz_l: np.ndarray) -> np.ndarray:
    if dem.crs is None:
        return xyz_l
    if frame is None:
        raise InputError("a DEM in a CRS needs the local frame to convert the ray")
    return np.atleast_2d(frame.crs_from_local(dem.crs, xyz_l))


def intersect_dem(dem: DemGrid, origin_l, direction_l, *, frame=None, max_range_m: float = 1e5,
                  tol_m: float = 1e-6):
    """The first point where the ray ``O + s d`` (s > 0, local frame) meets the DEM.

    Marches along the ray in steps of half the grid spacing (horizontally, and at most that much vertically),
    takes the first sign change of ``h_ray(s) - h_dem(s)`` and refines it by bisection to ``tol_m`` in range.
    Returns ``(xyz_l (3,), range_m, normal_l (3,))``, the normal being the DEM surface's upward unit normal at the
    hit in local axes; None if the ray leaves the grid (for a whole batch of samples) or passes ``max_range_m``.
    ``frame`` (:class:`iso.geometry.frames.LocalFrame`) is needed for a DEM in a CRS.
    """
    O = np.asarray(origin_l, dtype=float).reshape(3)
    d = np.asarray(direction_l, dtype=float).reshape(3)
    d = d / np.linalg.norm(d)
    ds = 0.5 * dem.spacing_m / max(np.hypot(d[0], d[1]), abs(d[2]))

    def f(s):
        p = _grid_coordinates(dem, frame, O + np.outer(np.atleast_1d(s), d))
        return p[:, 2] - dem.height_at(p[:, 0], p[:, 1])

    s0, f_prev, seen = 0.0, f(0.0)[0], False
    while True:
        if s0 >= max_range_m:
            return None
        s = s0 + ds * np.arange(1, _CHUNK + 1)
        fs = f(s)
        prev = np.concatenate([[f_prev], fs[:-1]])
        cross = np.flatnonzero(np.isfinite(prev) & np.isfinite(fs) & (prev > 0) & (fs <= 0))
        if cross.size:
            lo, hi = s[cross[0]] - ds, s[cross[0]]
            break
        finite = np.isfinite(fs)
        if seen and not np.any(finite):
            return None  # the ray has left the grid
        seen = seen or bool(np.any(finite))
        s0, f_prev = s[-1], fs[-1]
    while hi - lo > tol_m:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid)[0] > 0 else (lo, mid)
    s_hit = 0.5 * (lo + hi)
    X = O + s_hit * d
    return X, s_hit, dem_normal_l(dem, X, frame=frame)


def dem_normal_l(dem: DemGrid, X_l, *, frame=None) -> np.ndarray:
    """Upward unit normal (local axes) of the DEM's bilinear surface at the local point X (on the surface):
    two surface tangents from central differences at 1% of the spacing, converted to l."""
    X_l = np.asarray(X_l, dtype=float).reshape(3)
    h = 0.01 * dem.spacing_m
    p = _grid_coordinates(dem, frame, X_l[None, :])[0]
    off = np.array([[h, 0.0], [-h, 0.0], [0.0, h], [0.0, -h]])
    q = np.column_stack([p[0] + off[:, 0], p[1] + off[:, 1], dem.height_at(p[0] + off[:, 0], p[1] + off[:, 1])])
    if not np.all(np.isfinite(q)):
        return np.array([0.0, 0.0, 1.0])  # at the edge of the grid: take the vertical
    ql = q if dem.crs is None else frame.local_from_crs(dem.crs, q)
    nu = np.cross(ql[0] - ql[1], ql[2] - ql[3])
    nu = nu / np.linalg.norm(nu)
    return nu if nu[2] > 0 else -nu


@dataclass(frozen=True)
class TerrainMesh:
    """A triangle mesh of the terrain in the local frame: ``vertices_l`` (m, 3), ``triangles`` (k, 3) indices;
    ``sigma_height_m`` its height error. Intersected by :func:`iso.georef.intersect.intersect_mesh` (open3d)."""

    vertices_l: np.ndarray
    triangles: np.ndarray
    sigma_height_m: float = 0.0

    def __post_init__(self):
        V = np.array(self.vertices_l, dtype=float)
        T = np.array(self.triangles, dtype=np.int64)
        if V.ndim != 2 or V.shape[1] != 3 or T.ndim != 2 or T.shape[1] != 3 or len(T) == 0:
            raise InputError(f"a mesh needs vertices (m, 3) and triangles (k, 3), got {V.shape} and {T.shape}")
        if T.min() < 0 or T.max() >= len(V) or not np.all(np.isfinite(V)):
            raise InputError("mesh triangle indices out of range or vertices not finite")
        object.__setattr__(self, "vertices_l", V)
        object.__setattr__(self, "triangles", T)
        object.__setattr__(self, "sigma_height_m", float(self.sigma_height_m))


def read_mesh(path, frame, *, crs: str, sigma_height_m: float = 0.0) -> TerrainMesh:
    """Read a triangle mesh (PLY, OBJ, STL: whatever open3d reads) whose vertices are in ``crs`` (x, y,
    ellipsoidal height) and convert them to the local frame of ``frame``."""
    import open3d as o3d

    path = Path(path)
    if not path.is_file():
        raise InputError("file is missing", file=path)
    mesh = o3d.io.read_triangle_mesh(str(path))
    V, T = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
    if len(V) == 0 or len(T) == 0:
        raise InputError("no triangles could be read (not a mesh, or an unsupported format)", file=path)
    return TerrainMesh(frame.local_from_crs(crs, V), T, sigma_height_m)


def read_terrain(path, frame, *, crs: str, sigma_height_m: float = 0.0):
    """A DEM (``.asc``, ESRI ASCII grid) or a mesh (anything else open3d reads), coordinates in ``crs``."""
    if Path(path).suffix.lower() == ".asc":
        return read_dem(path, crs=crs, sigma_height_m=sigma_height_m)
    return read_mesh(path, frame, crs=crs, sigma_height_m=sigma_height_m)
