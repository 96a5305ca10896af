"""`hierctl reproduce`: the paper's comparison, P_E = 0.95 against 0.5 on the same world."""

from __future__ import annotations

import json
from contextlib import closing
from pathlib import Path
from typing import Annotated, Any

import typer

from app.commands.checks import bad, output_dir
from app.commands.progress import progress
from app.commands.run import (
    WORLD_OPTION,
    build_config,
    day_table,
    run_with_progress,
    write_outputs,
)
from app.execution.batch import run_on_dask
from app.execution.cluster import SchedulerUnreachable
from app.seeds import parse_seeds as seeds_of
from sim.config import RunConfig
from sim.findings import CHECKS, MARKS, RunOutline, paper_findings
from sim.results import RunResult, to_dict


def summary(label: str, r: RunResult) -> str:
    d1 = r.days[0]
    per_vehicle = "/".join(str(v.customers_planned) for v in d1.vehicles)
    strand = r.first_strand_day()
    return (
        f"{label}: day-1 customers per vehicle {per_vehicle}; served per day "
        f"{r.served_per_day()}; first day out of charge: {strand if strand else 'none'}"
    )


RUNS = {  # label: (P_E, re-planning mode, output sub-directory)
    "P_E = 0.95": (0.95, "never", "pe095"),
    "P_E = 0.5": (0.5, "never", "pe05"),
    "P_E = 0.5, on_divergence": (0.5, "on_divergence", "pe05_on_divergence"),
}


def parse_seeds(text: str) -> list[int]:
    """``--seeds`` as :func:`app.seeds.parse_seeds` reads it; a bad one is a usage error."""
    try:
        return seeds_of(text)
    except ValueError as e:
        raise typer.BadParameter(f"--seeds: {e}") from None


def _outline(config: dict[str, Any]) -> RunOutline:
    """One run on a Dask worker, reduced to what the checks read."""
    from sim.engine import run

    return RunOutline.of(run(RunConfig.model_validate(config)))


def _across_seeds(
    cfgs: dict[tuple[int, str], RunConfig], jobs: int, scheduler: str | None, out: Path
) -> None:
    """Every run of every seed as a Dask task (see :func:`run_on_dask`); the findings per
    seed."""
    outlines: dict[tuple[int, str], RunOutline] = {}
    keys = list(cfgs)
    tasks = [(cfgs[k].model_dump(mode="json"),) for k in keys]
    try:
        with (
            progress(len(tasks), "runs") as step,
            closing(run_on_dask(_outline, tasks, scheduler, jobs)) as done,
        ):
            for i, outline in done:
                key = keys[i]
                outlines[key] = outline
                first = outline.first_strand
                step(
                    f"seed {key[0]}, {key[1]}: {sum(outline.planned)} customers planned, "
                    + (f"first strand on day {first}" if first else "no strand")
                )
    except SchedulerUnreachable as e:
        raise bad("--scheduler", str(e)) from None
    except KeyboardInterrupt:
        typer.echo(f"interrupted after {len(outlines)} of {len(tasks)} runs; nothing written")
        raise typer.Exit(130) from None
    seeds = sorted({s for s, _ in cfgs})
    labels = [label for label in RUNS if (seeds[0], label) in cfgs]
    per_seed = {s: paper_findings(*(outlines[s, label] for label in labels)) for s in seeds}
    typer.echo(
        f"{'seed':>4} {'day 1':>6} {'first strand 0.5':>16}  " + " ".join(f"{k:>5}" for k in CHECKS)
    )
    for s, f in per_seed.items():
        first = outlines[s, "P_E = 0.5"].first_strand
        typer.echo(
            f"{s:>4} {f.measured['d1']:>6} {first or '-':>16}  "
            + " ".join(f"{MARKS[f.passed[k]]:>5}" for k in CHECKS)
        )
    passing = {k: sum(f.passed[k] is True for f in per_seed.values()) for k in CHECKS}
    undecided = {k for k in CHECKS if all(f.passed[k] is None for f in per_seed.values())}
    counts = ", ".join(f"{k} {'–' if k in undecided else passing[k]}" for k in CHECKS)
    typer.echo(f"seeds passing (of {len(seeds)}): {counts}")
    path = out / "findings.json"
    record = {
        "seeds": {
            str(s): {"passed": f.passed, "measured": f.measured} for s, f in per_seed.items()
        },
        "passing": passing,
        "checks": CHECKS,
    }
    path.write_text(json.dumps(record, indent=2, ensure_ascii=False))
    typer.echo(f"wrote {path}")


def reproduce(
    out: Annotated[Path, typer.Option(help="Output directory.")] = Path("out/reproduce"),
    seed: Annotated[int | None, typer.Option(help="Seed of the world and daily α.")] = None,
    seeds: Annotated[
        str | None,
        typer.Option(
            help="Several worlds, e.g. 0-9 or 0,3,7: the findings per seed and how many pass "
            "(no figures or per-run files; each run a Dask task, see --jobs, --scheduler).",
        ),
    ] = None,
    jobs: Annotated[
        int, typer.Option(min=1, help="Worker processes of the embedded Dask cluster (--seeds).")
    ] = 2,
    scheduler: Annotated[
        str | None,
        typer.Option(
            envvar="HIERCTL_SCHEDULER",
            help="Run --seeds on this Dask scheduler (tcp://HOST:8786; its workers need "
            "hierctl) instead of an embedded cluster of --jobs processes.",
        ),
    ] = None,
    days: Annotated[int | None, typer.Option(help="Days to simulate.")] = None,
    preset_name: Annotated[str, typer.Option("--preset", help="Named preset.")] = "paper",
    config: Annotated[
        Path | None, typer.Option("--config", help="JSON/TOML file overriding the preset.")
    ] = None,
    world: Annotated[Path | None, WORLD_OPTION] = None,
    on_divergence: Annotated[
        bool,
        typer.Option(
            "--on-divergence",
            help="Also run P_E 0.5 with on_divergence re-planning (decides the ondiv check).",
        ),
    ] = False,
    figures: Annotated[
        bool,
        typer.Option("--figures/--no-figures", help="Draw the overlay and each run's figures."),
    ] = True,
) -> None:
    """P_E = 0.95 vs 0.5 (plan once a day), one overlay figure, the summary and the paper's
    findings (sim.findings) printed and written to findings.json."""
    from sim.figures import compare

    if seed is not None and seeds is not None:
        raise typer.BadParameter("give --seed or --seeds, not both")
    labels = [k for k, (_, replan, _) in RUNS.items() if on_divergence or replan == "never"]

    warned: list[bool] = []  # the world file's warnings once, not once per run

    def cfg_of(label: str, s: int | None, **extra: object) -> RunConfig:
        pe, replan, _ = RUNS[label]
        options = {"p_e": pe, "seed": s, "days": days, "replan": replan, **extra}
        cfg = build_config(preset_name, config, options, world, warn=not warned)
        warned.append(True)
        return cfg

    if seeds is not None:
        cfgs = {
            (s, label): cfg_of(label, s, record_traces=False)
            for s in parse_seeds(seeds)
            for label in labels
        }  # all validated before the first run starts
        _across_seeds(cfgs, jobs, scheduler, output_dir(out))
        return
    by_label = {label: cfg_of(label, seed) for label in labels}
    # before the first run: a bad --out must not cost the runs
    for d in (out, *(out / RUNS[label][2] for label in labels)):
        output_dir(d)
    runs: dict[str, RunResult] = {}
    data: dict[str, dict[str, Any]] = {}  # each run serialised once, for files and figures
    for label, cfg in by_label.items():
        typer.echo(label)
        res = run_with_progress(cfg, label=label)
        typer.echo(day_table(res))
        data[label] = to_dict(res)
        write_outputs(res, out / RUNS[label][2], figures, data[label])
        runs[label] = res
    never = {k: v for k, v in data.items() if RUNS[k][1] == "never"}
    fig = compare.plot(never, out / "reproduce_pe.png") if figures else None
    typer.echo("summary")
    for label, r in runs.items():
        typer.echo("  " + summary(label, r))
    findings = paper_findings(*(RunOutline.of(r) for r in runs.values()))
    cfg0 = by_label["P_E = 0.95"]
    n_days = f"{cfg0.days} day" + ("s" if cfg0.days != 1 else "")
    typer.echo(f"the paper's findings on this world (seed {cfg0.seed}, {n_days})")
    for line in findings.lines():
        typer.echo("  " + line)
    path = out / "findings.json"
    record = {"seed": cfg0.seed, "passed": findings.passed, "measured": findings.measured}
    path.write_text(json.dumps(record, indent=2, ensure_ascii=False))
    typer.echo(f"wrote {f'{fig}, ' if fig else ''}{path} and per-run results under {out}")
