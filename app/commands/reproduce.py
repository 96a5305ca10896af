"""`hierctl reproduce`: the paper's comparison, P_E = 0.95 against 0.5 on the same world."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from app.commands.run import build_config, day_table, run_with_progress, write_outputs
from sim.findings import RunOutline, paper_findings
from sim.results import RunResult, to_dict


def summary(label: str, r: RunResult) -> str:
    d1 = r.days[0]
    per_vehicle = "/".join(str(v.customers_planned) for v in d1.vehicles)
    strand = r.first_strand_day()
    return (
        f"{label}: day-1 customers per vehicle {per_vehicle}; served per day "
        f"{r.served_per_day()}; first day out of charge: {strand if strand else 'none'}"
    )


def reproduce(
    out: Annotated[Path, typer.Option(help="Output directory.")] = Path("out/reproduce"),
    seed: Annotated[int | None, typer.Option(help="Seed of the world and daily α.")] = None,
    days: Annotated[int | None, typer.Option(help="Days to simulate.")] = None,
    preset_name: Annotated[str, typer.Option("--preset", help="Named preset.")] = "paper",
    config: Annotated[
        Path | None, typer.Option("--config", help="JSON/TOML file overriding the preset.")
    ] = None,
    on_divergence: Annotated[
        bool,
        typer.Option(
            "--on-divergence",
            help="Also run P_E 0.5 with on_divergence re-planning (decides the ondiv check).",
        ),
    ] = False,
) -> None:
    """P_E = 0.95 vs 0.5 (plan once a day), one overlay figure, the summary and the paper's
    findings (sim.findings) printed and written to findings.json."""
    from sim.figures import compare

    configs = {
        "P_E = 0.95": (0.95, "never", "pe095"),
        "P_E = 0.5": (0.5, "never", "pe05"),
    }
    if on_divergence:
        configs["P_E = 0.5, on_divergence"] = (0.5, "on_divergence", "pe05_on_divergence")
    cfgs = {
        label: build_config(
            preset_name, config, {"p_e": pe, "seed": seed, "days": days, "replan": replan}
        )
        for label, (pe, replan, _) in configs.items()
    }  # all validated before the first run starts
    runs: dict[str, RunResult] = {}
    for label, cfg in cfgs.items():
        typer.echo(label)
        res = run_with_progress(cfg, label=label)
        typer.echo(day_table(res))
        write_outputs(res, out / configs[label][2])
        runs[label] = res
    never = {k: v for k, v in runs.items() if "on_divergence" not in k}
    fig = compare.plot({k: to_dict(v) for k, v in never.items()}, out / "reproduce_pe.png")
    typer.echo("summary")
    for label, r in runs.items():
        typer.echo("  " + summary(label, r))
    outlines = [RunOutline.of(r) for r in runs.values()]
    findings = paper_findings(*outlines)
    cfg0 = next(iter(cfgs.values()))
    n_days = f"{cfg0.days} day" + ("s" if cfg0.days != 1 else "")
    typer.echo(f"the paper's findings on this world (seed {cfg0.seed}, {n_days})")
    for line in findings.lines():
        typer.echo("  " + line)
    path = out / "findings.json"
    record = {"seed": cfg0.seed, "passed": findings.passed, "measured": findings.measured}
    path.write_text(json.dumps(record, indent=2, ensure_ascii=False))
    typer.echo(f"wrote {fig}, {path} and per-run results under {out}")
