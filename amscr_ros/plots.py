"""Figures of the command line and the reports (matplotlib, Agg backend, PNG).

Axes follow model.md: angles in degrees from +y, counter-clockwise positive.
"""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from amscr_ros.model import EnergyMap, Mold, Response, TipScan, Workspace


def _plt() -> ModuleType:
    """matplotlib.pyplot on the Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    """Write the figure as PNG (110 dpi) and free it."""
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_energy_map(
    emap: EnergyMap, path: str | Path, *, response: Response | None = None
) -> Path:
    """Elastic, magnetic and total E*(phi, theta_n) in uJ, stable minima and snaps on the total."""
    plt = _plt()
    path = Path(path)
    phi = np.degrees(emap.phi_rad)
    tip = np.degrees(emap.tip_rad)
    scale = emap.energy_scale_j * 1e6
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.2), sharey=True, constrained_layout=True)
    extent = (phi[0], phi[-1], tip[0], tip[-1])
    for ax, data, title in zip(
        axes,
        (emap.elastic, emap.magnetic, emap.total),
        ("elastic", "magnetic", "total"),
        strict=True,
    ):
        vals = data * scale
        # the elastic part grows without bound at large |theta_n|: clip the colours to the
        # range where the postures are, so that the valleys (minima) stay visible
        vmin, vmax = (
            (np.percentile(vals, 0.5), np.percentile(vals, 60))
            if title == "total"
            else (None, None)
        )
        im = ax.imshow(
            vals,
            origin="lower",
            extent=extent,
            aspect="auto",
            cmap="viridis",
            vmin=vmin,
            vmax=vmax,
        )
        ax.set_title(f"{title} energy E* (uJ)")
        ax.set_xlabel("field direction phi (deg)")
        fig.colorbar(im, ax=ax, shrink=0.85)
    axes[0].set_ylabel("tip angle theta_n (deg)")
    mp, mt = emap.minima()
    axes[2].plot(
        np.degrees(mp), np.degrees(mt), "o", ms=1.2, mew=0, color="white", label="stable minima"
    )
    if response is not None:
        axes[2].plot(
            np.degrees(response.phi_rad),
            np.degrees(response.tip_rad),
            "-",
            color="red",
            lw=0.8,
            label="sweep 0 -> +360 -> -360 -> 0 deg",
        )
        for s in response.snaps:
            axes[2].annotate(
                "",
                xy=(np.degrees(s.phi_rad), np.degrees(s.tip_after_rad)),
                xytext=(np.degrees(s.phi_rad), np.degrees(s.tip_before_rad)),
                arrowprops={"arrowstyle": "->", "color": "orange", "lw": 1.5},
            )
        axes[2].legend(loc="lower right", fontsize=8)
    fig.suptitle(f"Reduced energy map: {emap.robot.describe()}", fontsize=10)
    return _save(fig, path)


def plot_design_curve(
    scan: TipScan, path: str | Path, *, conventional: Workspace | None = None
) -> Path:
    """|theta_max-| and theta_max+ against psi_tip, with the optimum and its plateau."""
    plt = _plt()
    path = Path(path)
    fig, ax = plt.subplots(figsize=(7.5, 4.5), constrained_layout=True)
    tips = np.degrees(scan.tips)
    ax.plot(tips, np.degrees(scan.abs_max_minus), label="|theta_max-|")
    if np.any(np.isfinite(scan.workspaces.max_plus)):
        ax.plot(tips, np.degrees(scan.workspaces.max_plus), "--", label="theta_max+")
    lo, hi = np.degrees(scan.plateau)
    ax.axvspan(
        lo,
        hi,
        color="orange",
        alpha=0.25,
        label=f"plateau (within 0.1 deg): {lo:.1f}..{hi:.1f} deg",
    )
    ax.plot(
        np.degrees(scan.optimal_tip),
        abs(np.degrees(scan.optimal_max_minus)),
        "o",
        color="red",
        label=f"optimum psi_tip = {np.degrees(scan.optimal_tip):.1f} deg, |theta_max-| = "
        f"{abs(np.degrees(scan.optimal_max_minus)):.2f} deg",
    )
    if conventional is not None:
        ax.axhline(
            abs(np.degrees(conventional.max_minus)),
            color="grey",
            lw=0.8,
            ls=":",
            label=f"conventional robot {abs(np.degrees(conventional.max_minus)):.1f} deg",
        )
    ax.set_xlabel(f"tip magnetization angle psi_tip (deg), {scan.pattern} pattern")
    ax.set_ylabel("extreme tip angle (deg)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_response(response: Response, path: str | Path, *, title: str | None = None) -> Path:
    """Tip angle against field direction (the hysteresis loop), snaps as arrows."""
    plt = _plt()
    path = Path(path)
    fig, ax = plt.subplots(figsize=(7.5, 4.5), constrained_layout=True)
    phi, tip = np.degrees(response.phi_rad), np.degrees(response.tip_rad)
    # break the line at snaps so that jumps are drawn as arrows, not as slopes
    jumps = np.flatnonzero(np.diff(response.branch) != 0)
    for seg in np.split(np.arange(phi.size), jumps + 1):
        ax.plot(phi[seg], tip[seg], "-", color="C0", lw=1.2)
    for s in response.snaps:
        ax.annotate(
            "",
            xy=(np.degrees(s.phi_rad), np.degrees(s.tip_after_rad)),
            xytext=(np.degrees(s.phi_rad), np.degrees(s.tip_before_rad)),
            arrowprops={"arrowstyle": "->", "color": "red"},
        )
    ax.set_xlabel("field direction phi (deg)")
    ax.set_ylabel("tip angle (deg)")
    ax.set_title(title or response.robot.describe(), fontsize=9)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_pattern_comparison(
    results: dict[str, Workspace], tip_deg: float, path: str | Path
) -> Path:
    """theta_max- and theta_max+ of each pattern at equal psi_tip."""
    plt = _plt()
    path = Path(path)
    names = list(results)
    minus = [abs(np.degrees(results[k].max_minus)) for k in names]
    plus = [np.degrees(results[k].max_plus) for k in names]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(7.5, 4.2), constrained_layout=True)
    ax.bar(x - 0.2, minus, 0.4, label="|theta_max-|")
    ax.bar(x + 0.2, plus, 0.4, label="theta_max+")
    for xi, v in zip(x, minus, strict=True):
        ax.text(xi - 0.2, v + 1, f"{v:.1f}", ha="center", fontsize=8)
    ax.set_xticks(x, names)
    ax.set_ylabel("extreme tip angle (deg)")
    ax.set_title(f"Patterns at psi_tip = {tip_deg:g} deg", fontsize=10)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_mold(mold: Mold, path: str | Path, *, title: str = "") -> Path:
    """Groove centreline and outline (mm)."""
    plt = _plt()
    path = Path(path)
    ring = mold.outline_mm()
    fig, ax = plt.subplots(figsize=(6, 5), constrained_layout=True)
    ax.fill(ring[:, 0], ring[:, 1], color="lightgrey", label="groove")
    ax.plot(mold.x_mm, mold.y_mm, "b--", lw=0.8, label="centreline")
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(title or "fixation mold groove", fontsize=9)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_accuracy_cost(rows: list[dict[str, float | str]], path: str | Path) -> Path:
    """Error of theta_max against time per workspace, one line per discretization."""
    plt = _plt()
    path = Path(path)
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    for disc in sorted({str(r["discretization"]) for r in rows}):
        sel = [r for r in rows if r["discretization"] == disc]
        t = [float(r["time_ms"]) for r in sel]
        e = [max(float(r["error_deg"]), 1e-12) for r in sel]
        ax.loglog(t, e, "o-", label=disc)
        for r, ti, ei in zip(sel, t, e, strict=True):
            ax.annotate(
                f"n={r['n']}", (ti, ei), fontsize=7, textcoords="offset points", xytext=(3, 3)
            )
    ax.set_xlabel("time per workspace (ms)")
    ax.set_ylabel("|theta_max - continuum| (deg)")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    return _save(fig, path)
