"""The simulated ground: a smooth random surface on a triangulated grid, and a tiny PLY writer/reader for it.

The surface is Gaussian-filtered white noise (an FFT on a grid padded against wrap-around), scaled to a
peak-to-peak ``relief_m`` around the mean ground, with most of its height variation at wavelengths near
``wavelength_m`` (filter width ``wavelength / (2 pi sqrt 2)``, where the radial spectrum peaks). Heights are
local-frame z: the random field minus the curvature drop of the ellipsoid (:func:`curvature_drop_m`), so the
field is the height above the mean-ground ellipsoidal height.

The terrain *is* the triangulated grid: each cell is split along its diagonal from (x0, y0) to (x1, y1), and
:meth:`Terrain.height_l` interpolates linearly on those triangles, so every simulated ground point lies exactly
on the mesh that :meth:`Terrain.write_ply` writes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iso.errors import InputError
from iso.textio import atomic_output
from iso.simulate.plan import curvature_drop_m
from iso.simulate.settings import TerrainSettings

#: Largest DEM the simulator builds (nodes); beyond it terrain.spacing_m is too fine for the block.
MAX_NODES = 4_000_000


@dataclass(frozen=True)
class Terrain:
    """A regular grid of local-frame heights ``z_l[j, i]`` at ``(x0 + i s, y0 + j s)``, s = ``spacing_m``."""

    x0: float
    y0: float
    spacing_m: float
    z_l: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.z_l.shape

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) in l."""
        ny, nx = self.shape
        return self.x0, self.y0, self.x0 + (nx - 1) * self.spacing_m, self.y0 + (ny - 1) * self.spacing_m

    def height_l(self, xy) -> np.ndarray:
        """z_l of the surface at horizontal positions ``xy`` (N, 2); NaN outside the grid."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        ny, nx = self.shape
        u = (xy[:, 0] - self.x0) / self.spacing_m
        v = (xy[:, 1] - self.y0) / self.spacing_m
        outside = ~((u >= 0) & (u <= nx - 1) & (v >= 0) & (v <= ny - 1))
        i = np.clip(np.floor(np.nan_to_num(u)), 0, nx - 2).astype(np.int64)
        j = np.clip(np.floor(np.nan_to_num(v)), 0, ny - 2).astype(np.int64)
        fu, fv = u - i, v - j
        z = self.z_l
        z00, z10, z01, z11 = z[j, i], z[j, i + 1], z[j + 1, i], z[j + 1, i + 1]
        upper = fu >= fv  # triangle (00, 10, 11); else (00, 11, 01)
        h = np.where(upper, z00 + fu * (z10 - z00) + fv * (z11 - z10), z00 + fv * (z01 - z00) + fu * (z11 - z01))
        h[outside] = np.nan
        return h

    def vertices_l(self) -> np.ndarray:
        """Grid nodes in l, (ny * nx, 3), row by row (index ``j * nx + i``)."""
        ny, nx = self.shape
        x = self.x0 + self.spacing_m * np.arange(nx)
        y = self.y0 + self.spacing_m * np.arange(ny)
        X, Y = np.meshgrid(x, y)
        return np.column_stack([X.ravel(), Y.ravel(), self.z_l.ravel()])

    def faces(self) -> np.ndarray:
        """Triangles (M, 3) of vertex indices, counter-clockwise seen from above, matching :meth:`height_l`."""
        ny, nx = self.shape
        jj, ii = np.meshgrid(np.arange(ny - 1), np.arange(nx - 1), indexing="ij")
        v00 = (jj * nx + ii).ravel()
        v10, v01, v11 = v00 + 1, v00 + nx, v00 + nx + 1
        upper = np.column_stack([v00, v10, v11])
        lower = np.column_stack([v00, v11, v01])
        return np.stack([upper, lower], axis=1).reshape(-1, 3)


def make_terrain(settings: TerrainSettings, bounds_xy, rng: np.random.Generator) -> Terrain:
    """A random terrain covering ``bounds_xy`` = (x_min, y_min, x_max, y_max) in l, plus ``settings.margin_m``."""
    s = settings.spacing_m
    x_min, y_min, x_max, y_max = (float(b) for b in bounds_xy)
    x0 = math.floor((x_min - settings.margin_m) / s) * s
    y0 = math.floor((y_min - settings.margin_m) / s) * s
    nx = int(math.ceil((x_max + settings.margin_m - x0) / s)) + 1
    ny = int(math.ceil((y_max + settings.margin_m - y0) / s)) + 1
    if nx * ny > MAX_NODES:
        raise InputError(f"the terrain grid would have {nx} x {ny} nodes (limit {MAX_NODES}); make it coarser",
                         column="terrain.spacing_m")
    field = _smooth_field(ny, nx, settings.wavelength_m / s, rng)
    field -= field.mean()
    ptp = np.ptp(field)
    field *= settings.relief_m / ptp if ptp > 0 else 0.0
    X, Y = np.meshgrid(x0 + s * np.arange(nx), y0 + s * np.arange(ny))
    z = field - curvature_drop_m(np.stack([X, Y], -1))
    z.setflags(write=False)
    return Terrain(x0, y0, s, z)


def _smooth_field(ny: int, nx: int, wavelength_cells: float, rng: np.random.Generator) -> np.ndarray:
    """Gaussian-filtered white noise on (ny, nx) cells, with the radial spectrum peaking at ``wavelength_cells``."""
    width = wavelength_cells / (2.0 * math.pi * math.sqrt(2.0))
    pad = int(math.ceil(4.0 * width)) + 1
    shape = (ny + 2 * pad, nx + 2 * pad)
    noise = rng.standard_normal(shape)
    ky = 2.0 * math.pi * np.fft.fftfreq(shape[0])[:, None]
    kx = 2.0 * math.pi * np.fft.rfftfreq(shape[1])[None, :]
    gain = np.exp(-0.5 * (kx**2 + ky**2) * width**2)
    field = np.fft.irfft2(np.fft.rfft2(noise) * gain, s=shape)
    return field[pad:pad + ny, pad:pad + nx]


# ----------------------------------------------------------------------------------------------------- PLY
_FACE_DTYPE = np.dtype([("n", "u1"), ("v", "<i4", (3,))])
#: Bytes within which a PLY header must end.
_PLY_MAX_HEADER_BYTES = 1 << 20


def write_ply(path: str | Path, vertices: np.ndarray, faces: np.ndarray, comments=()) -> None:
    """A binary little-endian PLY mesh: vertices as float64 x, y, z, triangles as int32 indices."""
    vertices = np.ascontiguousarray(vertices, dtype="<f8")
    face_rows = np.empty(len(faces), dtype=_FACE_DTYPE)
    face_rows["n"] = 3
    face_rows["v"] = faces
    header = ["ply", "format binary_little_endian 1.0"]
    header += [f"comment {c}" for c in comments]
    header += [f"element vertex {len(vertices)}", "property double x", "property double y", "property double z",
               f"element face {len(faces)}", "property list uchar int vertex_indices", "end_header"]
    with atomic_output(path, "wb") as fh:
        fh.write(("\n".join(header) + "\n").encode("ascii"))
        fh.write(vertices.tobytes())
        fh.write(face_rows.tobytes())


def read_ply(path: str | Path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Read back what :func:`write_ply` writes: (vertices (N, 3), faces (M, 3), comments). Anything else -- another
    PLY layout, a truncated file, face indices outside the vertices -- is an InputError naming the file."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", file=path) from None
    marker = b"end_header\n"
    at = data.find(marker, 0, _PLY_MAX_HEADER_BYTES)
    if not data.startswith(b"ply\n") or at < 0:
        raise InputError("not a PLY file (no 'ply' ... 'end_header' header)", file=path, line=1)
    end = at + len(marker)
    try:
        lines = data[:end].decode("ascii").splitlines()
    except UnicodeDecodeError:
        raise InputError("the PLY header is not ASCII text", file=path) from None
    comments = [ln[len("comment "):] for ln in lines if ln.startswith("comment ")]
    layout = [ln for ln in lines if not ln.startswith("comment ")]
    expected = ["ply", "format binary_little_endian 1.0", None, "property double x", "property double y",
                "property double z", None, "property list uchar int vertex_indices", "end_header"]
    counts = []
    if len(layout) == len(expected):
        for got, want, kind in zip(layout, expected, ("", "", "vertex", "", "", "", "face", "", "")):
            if want is None:
                parts = got.split()
                if len(parts) != 3 or parts[:2] != ["element", kind] or not parts[2].isascii() \
                        or not parts[2].isdigit():
                    break
                counts.append(int(parts[2]))
            elif got != want:
                break
    if len(counts) != 2:
        raise InputError("not the PLY layout iso writes (binary little-endian, double x y z vertices, uchar/int "
                         "triangles)", file=path)
    n_v, n_f = counts
    size = end + 24 * n_v + _FACE_DTYPE.itemsize * n_f
    if len(data) != size:
        raise InputError(f"the file has {len(data)} bytes; its header ({n_v} vertices, {n_f} faces) needs {size}"
                         f"{' (truncated?)' if len(data) < size else ''}", file=path)
    vertices = np.frombuffer(data, dtype="<f8", count=3 * n_v, offset=end).reshape(n_v, 3)
    rows = np.frombuffer(data, dtype=_FACE_DTYPE, count=n_f, offset=end + 24 * n_v)
    faces = rows["v"].astype(np.int64)
    if np.any(rows["n"] != 3):
        raise InputError("a face is not a triangle", file=path)
    if n_f and (faces.min() < 0 or faces.max() >= n_v):
        raise InputError(f"face indices outside the {n_v} vertices", file=path)
    if not np.all(np.isfinite(vertices)):
        raise InputError("a vertex is not finite", file=path)
    return vertices.copy(), faces, comments
