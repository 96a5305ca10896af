"""`hierctl study compare A B`: are two studies equivalent? (sim/equivalence.py)

A and B are stored study ids (in ``--database-url`` / ``HIERCTL_DATABASE_URL``) or files:
study.json, study.json.gz (a reference study) or study.csv. Cells are paired by (population,
seed, P_E, re-plan); ``--a-filter``/``--b-filter`` select cells first, and a field both
filter to different values (``--a-filter p_e=0.5 --b-filter p_e=0.95``) leaves the pairing
key, so one study's settings can be compared with each other. Writes compare.json and
compare.png to ``--out``; exit 0 equivalent, 1 not, 2 usage.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from app.commands.checks import bad, output_dir

FILTER_FIELDS = ("population", "seed", "p_e", "replan")


def _pairs(items: list[str], option: str) -> dict[str, str]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise bad(option, f"{item!r} is not NAME=VALUE")
        out[name.strip()] = value.strip()
    return out


def _margins(items: list[str]) -> dict[str, float]:
    from sim.equivalence import METRIC_NAMES

    out = {}
    for name, value in _pairs(items, "--margin").items():
        if name not in METRIC_NAMES:
            raise bad("--margin", f"unknown metric {name!r}; known: {', '.join(METRIC_NAMES)}")
        try:
            m = float(value)
        except ValueError:
            raise bad("--margin", f"{name}={value!r}: not a number") from None
        if not m > 0 or m == float("inf"):
            raise bad("--margin", f"{name}={value}: a margin is a positive number")
        out[name] = m
    return out


def _filters(items: list[str], option: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, value in _pairs(items, option).items():
        if name not in FILTER_FIELDS:
            raise bad(option, f"unknown field {name!r}; one of {', '.join(FILTER_FIELDS)}")
        try:
            out[name] = float(value) if name == "p_e" else int(value) if name == "seed" else value
        except ValueError:
            raise bad(option, f"{name}={value!r}: not a number") from None
    return out


def _keep(rows: list[dict[str, Any]], filters: dict[str, Any]) -> list[dict[str, Any]]:
    def match(r: dict[str, Any]) -> bool:
        return all((float(r[k]) if k == "p_e" else r[k]) == v for k, v in filters.items())

    return [r for r in rows if match(r)]


def _load(source: str, which: str, url: str | None) -> Any:
    from app.study_files import StudySourceError, load_file, load_stored

    path = Path(source)
    try:
        if source.isdigit() and not path.exists():
            if url is None:
                from app.commands import checks

                settings = checks.load_settings()
                url = checks.database_url(settings, set())
            return load_stored(int(source), url)
        return load_file(path)
    except StudySourceError as e:
        raise bad(which, str(e)) from None


def compare(
    a: Annotated[
        str,
        typer.Argument(metavar="A", help="Study A: a stored study id, study.json(.gz) or .csv."),
    ],
    b: Annotated[str, typer.Argument(metavar="B", help="Study B, the same kinds.")],
    margin: Annotated[
        list[str] | None,
        typer.Option(
            help="METRIC=VALUE: a margin other than the default (repeatable; the metrics and "
            "their defaults: docs/equivalence.md)."
        ),
    ] = None,
    allow_different: Annotated[
        str,
        typer.Option(
            help="Comma-separated fields that may differ: preset, days, config, conditioned, grid."
        ),
    ] = "",
    a_filter: Annotated[
        list[str] | None, typer.Option(help="FIELD=VALUE: only A's cells with it (repeatable).")
    ] = None,
    b_filter: Annotated[
        list[str] | None, typer.Option(help="FIELD=VALUE: only B's cells with it (repeatable).")
    ] = None,
    population: Annotated[
        str, typer.Option(help="Population compared (all, conditioned): a world per seed.")
    ] = "all",
    out: Annotated[Path, typer.Option(help="Output directory.")] = Path("out/compare"),
    database_url: Annotated[
        str | None,
        typer.Option(help="SQLAlchemy URL of stored studies (default: HIERCTL_DATABASE_URL)."),
    ] = None,
) -> None:
    """Paired by world: per metric the mean difference A − B with a 95 % interval and a TOST
    verdict at its margin. Exit 0 equivalent, 1 not, 2 usage."""
    from app.study_files import COMPARED_FIELDS, differing_fields
    from sim.equivalence import CELL_KEY, summary_lines
    from sim.equivalence import compare as compare_rows
    from sim.figures import equivalence as figure

    margins = _margins(margin or [])
    allowed = {f.strip() for f in allow_different.split(",") if f.strip()}
    unknown = allowed - set(COMPARED_FIELDS)
    if unknown:
        raise bad("--allow-different", f"unknown field {sorted(unknown)[0]!r}; one of "
                  f"{', '.join(COMPARED_FIELDS)}")  # fmt: skip
    fa = {"population": population, **_filters(a_filter or [], "--a-filter")}
    fb = {"population": population, **_filters(b_filter or [], "--b-filter")}
    output_dir(out)
    sa, sb = _load(a, "A", database_url), _load(b, "B", database_url)
    sa.rows, sb.rows = _keep(sa.rows, fa), _keep(sb.rows, fb)
    if not sa.rows or not sb.rows:
        empty = sa if not sa.rows else sb
        raise bad("A" if empty is sa else "B", f"{empty.name}: no cell left after the filters")
    fixed = {k for k in fa.keys() & fb.keys() if fa[k] != fb[k]}  # A's value against B's
    grid_names = {"p_e": "p_e", "seed": "seeds", "replan": "replan"}
    differ = differing_fields(sa, sb, ignore={grid_names[k] for k in fixed if k in grid_names})
    differ = [d for d in differ if d.split(":")[0] not in allowed]
    if differ:
        raise bad("B", f"{sb.name} is not the study {sa.name} is: {differ[0]} "
                  "(--allow-different names the fields that may differ)")  # fmt: skip
    key = [k for k in CELL_KEY if k not in fixed]
    try:
        res = compare_rows(sa.rows, sb.rows, margins=margins, key=key)
    except ValueError as e:
        raise bad("B", str(e)) from None
    record = {
        "a": {"source": sa.name, "filters": fa, "spec": sa.spec, **sa.meta},
        "b": {"source": sb.name, "filters": fb, "spec": sb.spec, **sb.meta},
        "allowed_different": sorted(allowed),
        **res,
    }
    (out / "compare.json").write_text(json.dumps(record, indent=2, ensure_ascii=False))
    png = figure.plot(res, out / "compare.png", f"{sa.name} − {sb.name}")
    for line in summary_lines(res, "A", "B"):
        typer.echo(line)
    typer.echo(f"wrote {out / 'compare.json'}, {png}")
    raise typer.Exit(0 if res["equivalent"] else 1)
