"""Fig. 4: customers planned per day, and the lowest planned vs actual SOC per day."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
from matplotlib.ticker import MaxNLocator


def plot_runs(
    runs: dict[str, dict[str, Any]], path: str | Path, vehicle: int | None = None
) -> Path:
    """Overlay several runs (label → results data); ``vehicle`` None = fleet totals / minimum."""
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for n, (label, data) in enumerate(runs.items()):
        col = f"C{n}"
        days = [d["day"] for d in data["days"]]
        vs = [
            [v for v in d["vehicles"] if vehicle is None or v["vehicle"] == vehicle]
            for d in data["days"]
        ]
        planned = [sum(v["customers_planned"] for v in x) for x in vs]
        served = [sum(v["customers_served"] for v in x) for x in vs]
        ax1.plot(days, planned, "o-", color=col, label=f"{label}: planned")
        ax1.plot(days, served, "x--", color=col, label=f"{label}: served")
        ax2.plot(days, [min(v["min_soc_planned"] for v in x) for x in vs], "o-", color=col,
                 label=f"{label}: planned min SOC")  # fmt: skip
        ax2.plot(days, [min(v["min_soc_actual"] for v in x) for x in vs], "x--", color=col,
                 label=f"{label}: actual min SOC")  # fmt: skip
        fails = [d["day"] for d, x in zip(data["days"], vs, strict=True)
                 if any(v["stranded"] for v in x)]  # fmt: skip
        if fails:
            ax2.scatter(fails, [0] * len(fails), marker="*", s=150, color=col, zorder=4,
                        label=f"{label}: out of charge")  # fmt: skip
    who = "fleet" if vehicle is None else f"vehicle {vehicle}"
    ax1.set_ylabel(f"customers ({who})")
    ax1.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts and days are whole
    ax2.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    ax2.set_ylabel("lowest SOC of the day")
    ax2.set_xlabel("day")
    ax2.axhline(0, color="k", lw=0.8)
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot(data: dict[str, Any], path: str | Path) -> Path:
    return plot_runs({f"P_E = {data['config']['p_e']:g}": data}, path)
