"""The report's figures, drawn with matplotlib (Agg backend, imported here only) from the report data (report.json).

Every function takes the data dict and returns PNG bytes, or None when the data it needs are absent. Sizes and
fonts are chosen for print: 7 inches wide (a page with margins), 150 dpi, 9 pt text, axes labelled with units,
one colour and marker per method, consistent across figures.
"""

from __future__ import annotations

import io

import numpy as np

#: Figure width (inches) and resolution (dots per inch) of every figure.
WIDTH_IN = 7.0
DPI = 150
#: Colours and markers per method (stable across figures).
STYLE = {"raw": ("#d62728", "o"), "direct": ("#ff7f0e", "s"), "iso": ("#1f77b4", "^"),
         "adjustment": ("#2ca02c", "D"), "truth": ("#7f7f7f", "v"), "reference": ("#000000", "x")}
ANGLE_NAMES = {"pok": ("phi", "omega", "kappa"), "opk": ("omega", "phi", "kappa")}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 8,
                         "xtick.labelsize": 8, "ytick.labelsize": 8, "axes.grid": True, "grid.alpha": 0.3})
    return plt


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return buf.getvalue()


def _style(name: str):
    return STYLE.get(name, ("#9467bd", "."))


def _arr(x) -> np.ndarray:
    return np.array([[np.nan if v is None else v for v in row] for row in x], dtype=float) if len(x) and \
        isinstance(x[0], (list, tuple)) else np.array([np.nan if v is None else v for v in x], dtype=float)


# ---------------------------------------------------------------------------------------------- boresight
def boresight(data: dict) -> bytes | None:
    """Boresight angles per method with +/- 1 sigma error bars, arcseconds, one panel per angle."""
    rows = [(m["name"], m["calibration"]) for m in data.get("methods", []) if m.get("calibration")
            and m["name"] != "raw"]
    if not rows:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(WIDTH_IN, 2.6))
    for k, (ax, angle) in enumerate(zip(axes, ("ax", "ay", "az"))):
        for j, (name, cal) in enumerate(rows):
            colour, marker = _style(name)
            v = cal["boresight_deg"][k] * 3600.0
            s = cal["boresight_sigma_deg"][k] * 3600.0
            ax.errorbar([j], [v], yerr=[s], fmt=marker, color=colour, capsize=3)
        ax.set_xticks(range(len(rows)), [n for n, _ in rows], rotation=30, ha="right")
        ax.set_title(f"{angle}")
        ax.set_ylabel("arcsec")
    fig.suptitle("Boresight (paper convention) with 1-sigma error bars")
    fig.tight_layout()
    return _png(fig)


# ------------------------------------------------------------------------------------------- check points
def rmse(data: dict) -> bytes | None:
    """Check-point RMSE east/north/up per method (bars, metres, log scale when they span a decade)."""
    rows = [(m["name"], m["check_points"]["stats"]) for m in data.get("methods", [])
            if m.get("check_points") and m["check_points"]["stats"].get("n")]
    if not rows:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(WIDTH_IN, 2.8))
    width = 0.8 / 3
    x = np.arange(len(rows))
    values = np.array([s["rmse_m"] for _, s in rows])
    for k, (axis, colour) in enumerate(zip(("east", "north", "up"), ("#4c72b0", "#55a868", "#c44e52"))):
        ax.bar(x + (k - 1) * width, values[:, k], width, label=axis, color=colour)
    ax.set_xticks(x, [n for n, _ in rows])
    ax.set_ylabel("check-point RMSE (m)")
    if values.max() > 10 * max(values.min(), 1e-9):
        ax.set_yscale("log")
    ax.legend(ncol=3)
    ax.set_title(f"Check-point RMSE per method ({rows[0][1]['n']} check points)")
    fig.tight_layout()
    return _png(fig)


def error_map(data: dict) -> bytes | None:
    """Map of the check points (output CRS E, N in km) with their horizontal error vectors, one panel per method,
    and the vertical error as the colour of the dot. Vectors scaled by a common factor written in the title."""
    cp = data.get("check_points") or {}
    rows = [m for m in data.get("methods", []) if m.get("check_points") and m["check_points"]["ids"]]
    if not rows or not cp.get("ids"):
        return None
    plt = _plt()
    xy = {p: np.array(v) for p, v in zip(cp["ids"], cp["xy"])}
    n = len(rows)
    all_xy = np.array(list(xy.values()))
    origin = np.round(all_xy.min(axis=0), -2)
    tall = np.ptp(all_xy[:, 1]) > 1.5 * np.ptp(all_xy[:, 0])
    cols = min(n, 3)
    nrows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(nrows, cols, figsize=(WIDTH_IN, (4.0 if tall else 2.8) * nrows + 0.5), squeeze=False)
    span = max(np.ptp(all_xy[:, 0]), np.ptp(all_xy[:, 1]), 1.0)
    for ax, m in zip(axes.ravel(), rows):
        c = m["check_points"]
        P = np.array([xy[p] for p in c["ids"]]) - origin
        d = _arr(c["d_m"]).reshape(-1, 3)
        horiz = np.hypot(d[:, 0], d[:, 1])
        scale = 0.15 * span / max(np.max(horiz), 1e-9)
        ax.scatter(P[:, 0] / 1e3, P[:, 1] / 1e3, c=d[:, 2], cmap="coolwarm", s=18, vmin=-np.abs(d[:, 2]).max(),
                   vmax=np.abs(d[:, 2]).max(), edgecolors="k", linewidths=0.3, zorder=3)
        ax.quiver(P[:, 0] / 1e3, P[:, 1] / 1e3, d[:, 0] * scale / 1e3, d[:, 1] * scale / 1e3, angles="xy",
                  scale_units="xy", scale=1.0, width=0.006, color=_style(m["name"])[0])
        ax.set_title(f"{m['name']}: max {np.max(horiz):.2g} m\nvectors x{scale:,.0f}", fontsize=8)
        ax.set_aspect("equal")
        ax.margins(0.15)
        ax.set_xlabel(f"E - {origin[0] / 1e3:.1f} km (km)", fontsize=8)
        ax.set_ylabel(f"N - {origin[1] / 1e3:.1f} km (km)", fontsize=8)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    fig.suptitle(f"Check-point errors ({data.get('output_crs')}): horizontal vectors scaled per panel,\n"
                 "vertical error as dot colour (blue down, red up)")
    fig.tight_layout()
    return _png(fig)


# ------------------------------------------------------------------------------------------------ attitude
def attitude(data: dict, k: int) -> bytes | None:
    """The paper's Figures 3-5: angle k (of the report's convention) per image of the original (raw), corrected and
    reference attitude (top), and their differences from the reference (bottom), degrees."""
    att = data.get("attitude") or {}
    methods = att.get("methods") or {}
    if not methods:
        return None
    names = ANGLE_NAMES.get(att.get("convention", "pok"), ("a1", "a2", "a3"))
    plt = _plt()
    ref = att.get("reference_deg")
    rows = 2 if ref is not None else 1
    fig, axes = plt.subplots(rows, 1, figsize=(WIDTH_IN, 2.3 * rows + 0.3), sharex=True, squeeze=False)
    x = np.arange(len(data["images"]["ids"]))
    for name, values in methods.items():
        v = _arr(values).reshape(-1, 3)[:, k]
        colour, marker = _style(name)
        axes[0, 0].plot(x, v, marker=marker, ms=2.5, lw=0.6, color=colour, label=name)
        if ref is not None:
            dv = (v - _arr(ref).reshape(-1, 3)[:, k] + 180.0) % 360.0 - 180.0
            axes[1, 0].plot(x, dv, marker=marker, ms=2.5, lw=0.6, color=colour, label=name)
    if ref is not None:
        axes[0, 0].plot(x, _arr(ref).reshape(-1, 3)[:, k], "x", ms=3, color="k",
                        label=f"reference ({att.get('reference')})")
        axes[1, 0].set_ylabel(f"{names[k]} - reference (deg)")
        axes[1, 0].axhline(0.0, color="k", lw=0.5)
    axes[0, 0].set_ylabel(f"{names[k]} (deg)")
    axes[-1, 0].set_xlabel("image (in file order)")
    axes[0, 0].legend(ncol=4, loc="best")
    fig.suptitle(f"{names[k]} per image ({att.get('convention')}, {att.get('crs')} axes): original, corrected, "
                 "reference")
    fig.tight_layout()
    return _png(fig)


def attitude_error(data: dict) -> bytes | None:
    """Geodesic attitude error of every image against the reference, per method, degrees (log scale)."""
    err = data.get("attitude_error_deg") or {}
    if not err:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(WIDTH_IN, 2.6))
    for name, values in err.items():
        v = _arr(values)
        colour, marker = _style(name)
        ax.plot(np.arange(len(v)), v, marker=marker, ms=2.5, lw=0.6, color=colour, label=name)
    ax.set_yscale("log")
    ax.set_xlabel("image (in file order)")
    ax.set_ylabel("attitude error (deg)")
    ax.set_title(f"Camera attitude error against the reference ({data.get('reference')}), geodesic angle")
    ax.legend(ncol=5)
    fig.tight_layout()
    return _png(fig)


# ------------------------------------------------------------------------------------------- adjustment
def bias(data: dict) -> bytes | None:
    """Attitude-bias states over time per body axis with a 1-sigma band, and the truth where known (deg); one
    column per flight (a comparison has the calibration and the evaluation flight)."""
    series = data.get("bias") or {}
    if not series:
        return None
    plt = _plt()
    flights = list(dict.fromkeys(s.get("flight", "") for s in series.values()))
    fig, axes = plt.subplots(3, len(flights), figsize=(WIDTH_IN, 5.5), sharex="col", squeeze=False)
    for name, s in series.items():
        col = flights.index(s.get("flight", ""))
        t = np.asarray(s["time_s"], dtype=float)
        b = _arr(s["bias_deg"]).reshape(-1, 3)
        sig = _arr(s["sigma_deg"]).reshape(-1, 3) if s.get("sigma_deg") is not None else None
        colour = _style(name.split(" ")[0])[0] if name != "truth" else "k"
        for k in range(3):
            ax = axes[k, col]
            ax.plot(t, b[:, k], "--" if name == "truth" else "-", color=colour, lw=0.9, label=name)
            if sig is not None:
                ax.fill_between(t, b[:, k] - sig[:, k], b[:, k] + sig[:, k], color=colour, alpha=0.2, lw=0)
    for col, flight in enumerate(flights):
        axes[0, col].set_title(f"flight {flight}", fontsize=9)
        axes[0, col].legend(fontsize=7)
        axes[-1, col].set_xlabel("time (s)")
        for k in range(3):
            axes[k, col].set_ylabel(f"body {'xyz'[k]} (deg)")
    fig.suptitle("INS attitude-bias states with 1-sigma band")
    fig.tight_layout()
    return _png(fig)


def residuals(data: dict) -> bytes | None:
    """Histograms of the normalised residuals (residual / sigma) per factor type, with the N(0, 1) density."""
    res = data.get("residuals") or {}
    panels = [(m, kind, h) for m, kinds in res.items() for kind, h in kinds.items() if h.get("counts")]
    if not panels:
        return None
    plt = _plt()
    cols = min(len(panels), 3)
    rows = int(np.ceil(len(panels) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(WIDTH_IN, 2.4 * rows + 0.4), squeeze=False)
    for ax, (method, kind, h) in zip(axes.ravel(), panels):
        edges = np.asarray(h["edges"], dtype=float)
        counts = np.asarray(h["counts"], dtype=float)
        width = np.diff(edges)
        total = counts.sum()
        ax.bar(edges[:-1], counts / max(total, 1) / width, width, align="edge", color="#4c72b0", alpha=0.8)
        z = np.linspace(edges[0], edges[-1], 200)
        ax.plot(z, np.exp(-0.5 * z**2) / np.sqrt(2 * np.pi), "k-", lw=0.8)
        rms_n = h.get("rms_normalized")
        ax.set_title(f"{method}\n{kind}: {int(h.get('n', total))} meas., rms {np.nan if rms_n is None else rms_n:.2f}",
                     fontsize=7)
        ax.set_xlabel("residual / sigma")
        ax.set_ylabel("density")
    for ax in axes.ravel()[len(panels):]:
        ax.set_visible(False)
    fig.suptitle("Normalised residuals per factor type (black: standard normal)")
    fig.tight_layout()
    return _png(fig)


def gnss_shift(data: dict) -> bytes | None:
    """The GNSS shifts of each adjustment that estimated more than one (per strip), east/north/up with 1-sigma
    error bars (m), one panel per component."""
    series = [(name, a["gnss_shift"]) for name, a in (data.get("adjustments") or {}).items()
              if a.get("gnss_shift") and len(a["gnss_shift"].get("units") or {}) > 1]
    if not series:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(WIDTH_IN, 2.6))
    units = list(dict.fromkeys(u for _, g in series for u in g["units"]))
    for j, (name, g) in enumerate(series):
        colour, marker = _style(name.split(" ")[0])
        x = np.array([units.index(u) for u in g["units"]], dtype=float) + 0.15 * (j - (len(series) - 1) / 2)
        v = _arr([rec["offset_m"] for rec in g["units"].values()]).reshape(-1, 3)
        s = _arr([rec["sigma_m"] for rec in g["units"].values()]).reshape(-1, 3)
        for k, ax in enumerate(axes):
            ax.errorbar(x, v[:, k], yerr=s[:, k], fmt=marker, color=colour, capsize=2, ms=4, lw=0.8, label=name)
    for k, ax in enumerate(axes):
        ax.set_xticks(range(len(units)), units, rotation=30 if len(units) > 6 else 0, fontsize=7)
        ax.set_title(("east", "north", "up")[k])
        ax.set_xlabel("strip")
        ax.set_ylabel("m")
    if len(series) > 1:
        axes[0].legend(fontsize=7)
    fig.suptitle("GNSS shift per strip (GNSS minus adjusted, local ENU) with 1-sigma error bars")
    fig.tight_layout()
    return _png(fig)


#: The figures in report order: (id, caption, function).
FIGURES = (
    ("boresight", "Boresight per method, 1-sigma error bars (arcsec)", boresight),
    ("gnss-shift", "GNSS shift per strip, 1-sigma error bars (m)", gnss_shift),
    ("rmse", "Check-point RMSE per method (m)", rmse),
    ("attitude-phi", "phi per image: original, corrected, reference (paper Figure 3)", lambda d: attitude(d, 0)),
    ("attitude-omega", "omega per image (paper Figure 4)", lambda d: attitude(d, 1)),
    ("attitude-kappa", "kappa per image (paper Figure 5)", lambda d: attitude(d, 2)),
    ("attitude-error", "Attitude error per image against the reference (deg)", attitude_error),
    ("error-map", "Map of check-point error vectors", error_map),
    ("bias", "Attitude-bias states over time with 1-sigma band", bias),
    ("residuals", "Residual histograms per factor type", residuals),
)


def render_all(data: dict, progress=None) -> dict[str, bytes]:
    """Every figure the data allow: {figure id: PNG bytes}. ``progress(text)``: told before each figure is drawn
    and once at the end, with the time taken."""
    import time

    out = {}
    t0 = time.perf_counter()
    for k, (fid, _, fn) in enumerate(FIGURES, start=1):
        if progress:
            progress(f"drawing figure {k}/{len(FIGURES)}: {fid}")
        png = fn(data)
        if png:
            out[fid] = png
    if progress:
        progress(f"{len(out)} figures drawn in {time.perf_counter() - t0:.1f} s")
    return out
