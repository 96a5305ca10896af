"""The paper's findings over many worlds: a real study's output as docs/benchmarks.md's `paper`.

Reads the ``study.json`` that ``hierctl study`` wrote (the statistics are computed there, from
the stored runs: sim/study.py) and writes section ``paper``: per population, per P_E and
re-plan mode, each finding's rate with its Wilson 95 % interval, customers served per day
with its 95 % band, the failure rates; the paired comparisons with their p-values and the
number of worlds; the recommendation under the study's risk threshold; the wall time and
the workers. Nothing is recomputed here, so the section is exactly what the study printed.

Run: .venv/bin/hierctl study --preset paper --seeds 0-29 --pe 0.5,0.95 \\
         --replan never,on_divergence --conditioned --max-fail-rate 0.05 --out out/study
     .venv/bin/python -m bench.bench_study out/study [--no-write]
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from bench._report import machine_line, write_section

LABEL = {
    "all": "every generated world (the headline)",
    "conditioned": "conditioned: worlds redrawn until every customer is reachable under the "
    "priors (`world.resample_unreachable`)",
}


def pct(rate: dict[str, Any], digits: int = 0) -> str:
    """A Wilson rate as '47 % [30, 64] (14/30)'; '–' when no world decides it."""
    if not rate["n"]:
        return "–"
    r, lo, hi = (100 * rate[k] for k in ("rate", "lo", "hi"))
    return f"{r:.{digits}f} % [{lo:.{digits}f}, {hi:.{digits}f}] ({rate['k']}/{rate['n']})"


def deff(cell: dict[str, Any]) -> str:
    """The failed vehicle-day rate's design effect (world clustering), where it has one."""
    d = cell["fail_rate"].get("design_effect")
    return "" if d is None else f" deff {d:.1f}"


def band(b: dict[str, Any], digits: int = 1) -> str:
    if b["mean"] is None:
        return "–"
    return f"{b['mean']:.{digits}f} [{b['lo']:.{digits}f}, {b['hi']:.{digits}f}]"


def p_value(p: float | None) -> str:
    if p is None:
        return "–"
    return f"{p:.2g}" if p >= 0.001 else f"{p:.1e}"


def unreachable(runs: list[dict[str, Any]], population: str) -> str:
    """Customers out of reach on day 1 per world (one run per seed: they share the world)."""
    per_seed = {
        r["seed"]: r["unreachable_day1"]
        for r in runs
        if r["population"] == population and r["unreachable_day1"] is not None
    }
    if not per_seed:
        return "–"
    values = list(per_seed.values())
    worlds = sum(v > 0 for v in values)
    return (
        f"{worlds} of {len(values)} worlds leave customers out of reach on day 1 "
        f"(mean {sum(values) / len(values):.1f} per world, max {max(values)})"
    )


def unfinished(runs: list[dict[str, Any]], population: str) -> str:
    """The cells of the population whose run did not succeed, by status."""
    left: dict[str, int] = {}
    for r in runs:
        if r["population"] == population and r["status"] != "succeeded":
            left[r["status"]] = left.get(r["status"], 0) + 1
    if not left:
        return ""
    what = ", ".join(f"{n} {status}" for status, n in sorted(left.items()))
    return f" Not analysed: {what} (their worlds count only where every cell compared ran)."


def population_section(name: str, pop: dict[str, Any], runs: list[dict[str, Any]]) -> list[str]:
    lines = [
        f"### {LABEL.get(name, name)}",
        "",
        f"{pop['n_worlds']} worlds; {unreachable(runs, name)}.{unfinished(runs, name)}",
        "",
        "| P_E | re-plan | worlds | d1 | rise | safe (0 out of charge in 20 d) "
        "| out of charge ≤ 14 d | failed vehicle-days | worlds with a failure "
        "| served per day | served per run |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for pe, modes in pop["cells"].items():
        for mode, c in modes.items():
            lines.append(
                f"| {pe} | {mode} | {c['n_worlds']} | {pct(c['d1'])} | {pct(c['rise'])} | "
                f"{pct(c['safe'])} | {pct(c['fail'])} | {pct(c['fail_rate'], 1)}{deff(c)} | "
                f"{pct(c['worlds_failing'])} | {band(c['served_day_mean'])} | "
                f"{band(c['customers_served'], 0)} |"
            )
    comp = pop["comparisons"]
    lines += ["", "Paired by world:", ""]
    for mode, t in comp.get("fail", {}).items():
        lines.append(
            f"- out of charge within 14 days, P_E {t['x']} vs {t['y']} ({mode}): only at "
            f"{t['x']} in {t['x_only']} worlds, only at {t['y']} in {t['y_only']}; exact "
            f"McNemar p = {p_value(t['p'])}, {t['n']} worlds"
        )
    for mode, t in comp.get("fast", {}).items():
        lines.append(
            f"- customers planned on days 2–7, P_E {t['x']} vs {t['y']} ({mode}): "
            f"{t['mean_x']:.1f} vs {t['mean_y']:.1f} per world; Wilcoxon p = "
            f"{p_value(t['p'])}, {t['n']} worlds; {t['x']} ahead in {pct(t['fast'])}"
        )
    for pe, t in comp.get("ondiv", {}).items():
        lines.append(
            f"- failed vehicle-days per world at P_E {pe}, on_divergence vs never: "
            f"{t['mean_x']:.2f} vs {t['mean_y']:.2f}; Wilcoxon p = {p_value(t['p'])}, "
            f"{t['n']} worlds; fewer with on_divergence in {pct(t['ondiv'])}"
        )
    for rec in pop.get("recommendation", {}).values():
        lines.append(f"- recommendation: {rec['statement']}")
    return [*lines, ""]


def report(record: dict[str, Any]) -> str:
    stats, spec = record["stats"], record["spec"]
    span = record.get("span_s")
    workers = record.get("workers")
    wall = f"{span / 60:.0f} min" if span else "unknown"
    head = [
        "## Paper reproduction over many worlds (`hierctl study`)",
        "",
        machine_line(),
        "",
        f"`{spec['preset']}` preset, seeds {spec['seeds'][0]}–{spec['seeds'][-1]} "
        f"({len(spec['seeds'])} worlds), P_E {', '.join(map(str, spec['p_e']))}, re-plan "
        f"{', '.join(spec['replan'])}, {record['progress']['runs_total']} runs "
        f"({record['progress']['runs_succeeded']} succeeded), wall time {wall} from the first "
        f"run's start to the last one's end on {workers or '?'} Dask workers (embedded "
        "cluster, this 2-core machine, shared with other jobs). Rates with Wilson 95 % "
        "intervals (k/n: worlds where the check is decided), means with Student-t 95 % bands. "
        "Checks as in `sim/findings.py`: **d1** day-1 customers per vehicle within 6 ± 1.5; "
        "**rise** mean planned customers of the last 5 days above day 1; **safe** no vehicle "
        "out of charge in 20 days; out of charge within 14 days (the paper's failure at "
        "P_E 0.5). A *failed vehicle-day* is any failure: out of charge, late or not back "
        "(its interval takes the world as the unit: Wilson at the effective number of "
        "vehicle-days, n / design effect, shown as *deff*; failures cluster within worlds, "
        "hence also *worlds with a failure*).",
        "",
    ]
    body = []
    for name, pop in stats["populations"].items():
        body += population_section(name, pop, record["runs"])
    command = (
        f"hierctl study --preset {spec['preset']} --seeds {spec['seeds'][0]}-{spec['seeds'][-1]} "
        f"--pe {','.join(map(str, spec['p_e']))} --replan {','.join(spec['replan'])}"
        + (f" --days {spec['days']}" if spec.get("days") else "")
        + (" --conditioned" if spec.get("conditioned") else "")
        + (f" --max-fail-rate {spec['max_fail_rate']}" if spec.get("max_fail_rate") else "")
        + " --out DIR"
    )
    tail = [f"Reproduce: `.venv/bin/{command}`, then `.venv/bin/python -m bench.bench_study DIR`."]
    return "\n".join(head + body + tail)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="the --out directory of hierctl study")
    ap.add_argument("--no-write", action="store_true", help="print only")
    ap.add_argument("--note", default="", help="a paragraph on what was run (commit, machine)")
    args = ap.parse_args(argv)
    path = args.out / "study.json"
    if not path.is_file():
        ap.error(f"{path}: no study.json (run hierctl study --out {args.out} first)")
    record = json.loads(path.read_text())
    text = report(record)
    if args.note:  # after the machine line: what code and circumstances the figures are of
        head, sep, rest = text.partition("\n\n`")
        machine, _, intro = head.rpartition("\n\n")
        text = f"{machine}\n\n{intro}\n\n{args.note}{sep}{rest}" if sep else text
    print(text)
    if not args.no_write:
        write_section("paper", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
