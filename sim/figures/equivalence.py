"""The equivalence figure: per metric, the mean paired difference A − B with its 95 % and
90 % intervals against the ±margin band (sim/equivalence.py). Each metric on its own row in
units of its margin, so metrics of different units share one axis: the band is [−1, 1]."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt  # sim.figures has chosen the Agg back end


def plot(res: dict[str, Any], path: Path, title: str = "A − B") -> Path:
    metrics = list(res["metrics"].values())
    fig, ax = plt.subplots(figsize=(9, 0.55 * len(metrics) + 1.6))
    ax.axvspan(-1, 1, color="tab:green", alpha=0.12, label="±margin")
    ax.axvline(0, color="grey", lw=0.8)
    for row, s in enumerate(reversed(metrics)):
        m = s["margin"]
        if s["mean"] is None:
            ax.text(0, row, "no pairs", ha="center", va="center", fontsize=8)
            continue
        colour = {True: "tab:green", False: "tab:red", None: "tab:grey"}[s["equivalent"]]
        if s["lo"] is not None:
            ax.plot([s["lo"] / m, s["hi"] / m], [row, row], color=colour, lw=1.5)
            ax.plot([s["lo90"] / m, s["hi90"] / m], [row, row], color=colour, lw=4, alpha=0.6)
        ax.plot(s["mean"] / m, row, "o", color=colour)
    ax.set_yticks(range(len(metrics)))
    ax.set_yticklabels([f"{s['label']} (±{s['margin']:g} {s['unit']})" for s in reversed(metrics)],
                       fontsize=8)  # fmt: skip
    verdict = "equivalent" if res["equivalent"] else "not equivalent"
    ax.set_title(f"{title}: {res['n_worlds']} worlds, {res['n_pairs']} paired cells — {verdict}",
                 fontsize=9)  # fmt: skip
    ax.set_xlabel("mean paired difference / margin (thin: 95 % interval, thick: 90 %, TOST)")
    lim = max([2.0] + [abs(v) / s["margin"] for s in metrics for v in (s["lo"], s["hi"])
                       if v is not None])  # fmt: skip
    ax.set_xlim(-lim * 1.05, lim * 1.05)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
