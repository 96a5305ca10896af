"""Figures of a study: failure rate, customers served and first failure day against P_E.

Drawn from the plain data of :func:`sim.study.analyse` (live or read back from JSON), so a
stored study can be plotted again. P_E sits on evenly spaced categories, not a linear axis:
the values a study compares crowd near 1 (0.95, 0.99).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt  # sim.figures has chosen the Agg back end
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

_MARKERS = ["o", "s", "^", "D", "v"]  # per population in the failure-rate figure


def _modes(stats: dict[str, Any]) -> list[str]:
    return list(stats.get("replan") or []) or ["(none)"]


def _no_data(ax: Axes, text: str = "no runs in this study") -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes)


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _fail_rate(stats: dict[str, Any], path: Path) -> Path:
    """Failed vehicle-days (%) per P_E with 95 % bars on the world as the unit (Wilson at the
    effective number of vehicle-days, sim.study.clustered_rate): a line per mode, a marker per
    population."""
    pes, modes = list(stats.get("p_e") or []), _modes(stats)
    fig, ax = plt.subplots(figsize=(8, 5))
    drawn = False
    lines = max(len(modes) * len(stats["populations"]), 1)
    width = 0.3 / lines  # side by side around each P_E, so the bars do not overlap
    for j, (pop, ps) in enumerate(stats["populations"].items()):
        for m, mode in enumerate(modes):
            xs: list[float] = []
            ys: list[float] = []
            err: list[list[float]] = [[], []]
            for i, pe in enumerate(pes):
                c = ps["cells"].get(pe, {}).get(mode)
                if c is None or c["fail_rate"]["rate"] is None:
                    continue
                r = c["fail_rate"]
                xs.append(i + (j * len(modes) + m - (lines - 1) / 2) * width)
                ys.append(100 * r["rate"])
                err[0].append(100 * (r["rate"] - r["lo"]))
                err[1].append(100 * (r["hi"] - r["rate"]))
            if xs:
                drawn = True
                ax.errorbar(
                    xs,
                    ys,
                    yerr=err,
                    color=f"C{m}",
                    marker=_MARKERS[j % len(_MARKERS)],
                    ls="-" if j == 0 else "--",
                    capsize=3,
                    label=f"{pop}, {mode}",
                )
    limit = stats.get("max_fail_rate")
    if limit is not None:
        ax.axhline(100 * limit, color="k", lw=0.8, ls=":", label=f"limit {100 * limit:g} %")
    if not drawn:
        _no_data(ax)
    ax.set_xticks(range(len(pes)), pes)
    ax.set_xlim(-0.5, max(len(pes), 1) - 0.5)
    ax.set_xlabel("P_E")
    ax.set_ylabel("failed vehicle-days [%]")
    ax.set_title("failure rate per P_E (95 % interval, the world as the unit)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    if drawn:
        ax.legend(fontsize=8)
    return _save(fig, path)


def _grid(
    stats: dict[str, Any], height: float = 3.2
) -> tuple[Figure, np.ndarray, list[str], list[str]]:
    """One panel per (population, mode): rows populations, columns modes (``squeeze=False``:
    the axes are always a 2-d array)."""
    pops, modes = list(stats["populations"]) or ["(none)"], _modes(stats)
    fig, axes = plt.subplots(
        len(pops),
        len(modes),
        figsize=(5.5 * len(modes), height * len(pops)),
        squeeze=False,
        sharex=True,
    )
    return fig, axes, pops, modes


def _served(stats: dict[str, Any], path: Path) -> Path:
    """Mean customers served per day (fleet) with a 95 % band, a line per P_E."""
    fig, axes, pops, modes = _grid(stats)
    cmap = plt.get_cmap("viridis")
    pes = list(stats.get("p_e") or [])
    for r, pop in enumerate(pops):
        for m, mode in enumerate(modes):
            ax, drawn = axes[r][m], False
            cells = stats["populations"].get(pop, {}).get("cells", {})
            for i, pe in enumerate(pes):
                c = cells.get(pe, {}).get(mode)
                bands = [] if c is None else c["served_per_day"]
                pts = [(d + 1, b) for d, b in enumerate(bands) if b["mean"] is not None]
                if not pts:
                    continue
                drawn, n = True, c["n_worlds"]
                col = cmap(i / max(len(pes) - 1, 1))
                days = [d for d, _ in pts]
                ax.plot(
                    days,
                    [b["mean"] for _, b in pts],
                    "o-",
                    ms=3,
                    color=col,
                    label=f"P_E {pe} ({n} world{'s' * (n != 1)})",
                )
                ax.fill_between(
                    days, [b["lo"] for _, b in pts], [b["hi"] for _, b in pts], color=col, alpha=0.2
                )
            if drawn:
                ax.legend(fontsize=7)
            else:
                _no_data(ax, "no served counts")
            ax.set_title(f"{pop}, {mode}", fontsize=10)
            ax.set_ylabel("customers served (fleet)")
            ax.xaxis.set_major_locator(MaxNLocator(integer=True, min_n_ticks=1))
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("day")
    fig.suptitle("customers served per day: mean over worlds, 95 % band")
    return _save(fig, path)


def _first_failure(stats: dict[str, Any], path: Path) -> Path:
    """Worlds by the first day a vehicle failed (any failure): a histogram per P_E (rows) and
    population and mode (columns), the worlds with no failure counted in each panel."""
    pes = list(stats.get("p_e") or []) or ["(none)"]
    modes = _modes(stats)
    cols = [(pop, m) for pop in stats["populations"] for m in modes] or [("(none)", modes[0])]
    size = (max(4.2 * len(cols), 7.0), 2.2 * len(pes) + 0.8)
    fig, axes = plt.subplots(len(pes), len(cols), figsize=size, squeeze=False, sharex=True,
                             sharey=True)  # fmt: skip
    days = max(
        (len(c["planned_per_day"]) for ps in stats["populations"].values()
         for by_mode in ps["cells"].values() for c in by_mode.values()),
        default=1,
    )  # fmt: skip
    for r, pe in enumerate(pes):
        for k, (pop, mode) in enumerate(cols):
            ax = axes[r][k]
            c = stats["populations"].get(pop, {}).get("cells", {}).get(pe, {}).get(mode)
            if c is None:
                _no_data(ax, "not in the study")
            else:
                hist = c["first_failure_day"]
                ds = sorted(int(d) for d in hist["days"])
                ax.bar(ds, [hist["days"][str(d)] for d in ds], width=0.8,
                       color=f"C{modes.index(mode)}")  # fmt: skip
                ax.text(0.98, 0.92, f"no failure: {hist['none']} of {c['n_worlds']} worlds",
                        ha="right", va="top", fontsize=8, transform=ax.transAxes)  # fmt: skip
            if r == 0:
                ax.set_title(f"{pop}, {mode}", fontsize=10)
            if k == 0:
                ax.set_ylabel(f"P_E {pe}\nworlds")
            ax.set_xlim(0.4, days + 0.6)
            ax.xaxis.set_major_locator(MaxNLocator(integer=True, min_n_ticks=1))
            ax.yaxis.set_major_locator(MaxNLocator(integer=True, min_n_ticks=1))
            ax.grid(alpha=0.3, axis="y")
    top = max((n for ps in stats["populations"].values() for by_mode in ps["cells"].values()
               for c in by_mode.values() for n in c["first_failure_day"]["days"].values()),
              default=0)  # fmt: skip
    axes[0][0].set_ylim(0, 1.3 * max(top, 1))  # shared: room for the count of no failure
    for ax in axes[-1]:
        ax.set_xlabel("first day a vehicle failed")
    fig.suptitle("first failure day per world (out of charge, late or not back)")
    return _save(fig, path)


def plot(stats: dict[str, Any], out_dir: str | Path) -> list[Path]:
    """The three study figures as PNG files in ``out_dir``: failure rate, customers served,
    first failure day."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [
        _fail_rate(stats, out / "study_fail_rate.png"),
        _served(stats, out / "study_served.png"),
        _first_failure(stats, out / "study_first_failure.png"),
    ]
