"""Reference results stored as data, compared at a stated tolerance (as do-mpc's tests do).

A hash of every float says only that something moved, and it moves with the BLAS kernel a
machine selects (1e-14 .. 1e-11 on a 2-day run, every count equal). A reference kept as data
says *what* moved: counts, nodes, flags and strings are compared exactly, floats within
``atol + rtol·|expected|``, and the first difference names its day, vehicle, field and both
values.

:func:`of_run` is a run's results (:func:`sim.results.to_dict`) without what is not a
result or too bulky to keep: wall times, the per-step traces and the batch plans' sampled
curves (the plans' times and energies stay). :func:`differences` walks two such trees.
"""

from __future__ import annotations

import gzip
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sim.results import RunResult, to_dict

# Floats: 1e-6 absolute (s, SOC %, m) plus 1e-6 relative. Kernels differ by < 1e-10 on the
# stored runs (measured, docs/engine.md); one control step is 0.1 s, one arrival tolerance
# moves SOC by ~1e-1: a moved step or a moved decision is far outside this.
ATOL = 1e-6
RTOL = 1e-6
_DROPPED = {"timing", "planning_s", "trace", "plan_t", "plan_soc"}


def of_run(result: RunResult) -> dict[str, Any]:
    """The run's results as a reference tree (plain JSON data)."""
    tree: dict[str, Any] = _strip(to_dict(result))
    return tree


def _strip(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if k not in _DROPPED}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


def save(ref: dict[str, Any], path: Path) -> None:
    """Write ``ref`` as gzip'd JSON (no name, mtime 0: the same tree gives the same bytes)."""
    data = json.dumps(ref, sort_keys=True, separators=(",", ":")).encode()
    with path.open("wb") as f, gzip.GzipFile(filename="", fileobj=f, mode="wb", mtime=0) as gz:
        gz.write(data)


def load(path: Path) -> dict[str, Any]:
    with gzip.open(path, "rt") as f:
        data: dict[str, Any] = json.load(f)
    return data


@dataclass(frozen=True)
class Difference:
    """One field that differs: where (a readable path) and both values."""

    where: str
    expected: Any
    actual: Any
    why: str

    def __str__(self) -> str:
        return f"{self.where}: expected {self.expected!r}, got {self.actual!r} ({self.why})"


def differences(
    expected: Any, actual: Any, *, atol: float = ATOL, rtol: float = RTOL, limit: int = 20
) -> list[Difference]:
    """The first ``limit`` differences of two reference trees, in document order (days in
    order, so the first is the earliest day that moved)."""
    out: list[Difference] = []
    _walk(expected, actual, "", atol, rtol, out, limit)
    return out


def _is_float(x: Any) -> bool:
    return isinstance(x, float) or (isinstance(x, int) and not isinstance(x, bool))


def _label(path: str, key: Any, node: Any) -> str:
    """``day 2``/``vehicle 1`` for the records that carry their number, else the key."""
    if isinstance(node, dict) and isinstance(key, int):
        for name in ("day", "vehicle"):
            if name in node and isinstance(node[name], int):
                return f"{path} › {name} {node[name]}" if path else f"{name} {node[name]}"
    part = f"[{key}]" if isinstance(key, int) else (f".{key}" if path else str(key))
    return f"{path}{part}"


def _walk(e: Any, a: Any, path: str, atol: float, rtol: float, out: list[Difference],
          limit: int) -> None:  # fmt: skip
    if len(out) >= limit:
        return
    if isinstance(e, dict) and isinstance(a, dict):
        for k in list(e) + [k for k in a if k not in e]:
            if k not in a or k not in e:
                out.append(Difference(_label(path, k, None), e.get(k), a.get(k), "missing field"))
            else:
                _walk(e[k], a[k], _label(path, k, e[k]), atol, rtol, out, limit)
        return
    if isinstance(e, list) and isinstance(a, list):
        if len(e) != len(a):
            out.append(Difference(path, f"{len(e)} items", f"{len(a)} items", "length"))
        for i, (u, v) in enumerate(zip(e, a, strict=False)):
            _walk(u, v, _label(path, i, u), atol, rtol, out, limit)
        return
    exact_types = (bool, str, type(None))
    if (
        isinstance(e, exact_types)
        or isinstance(a, exact_types)
        or not (_is_float(e) and _is_float(a))
    ):
        if e != a or type(e) is not type(a):
            out.append(Difference(path, e, a, "differs"))
        return
    if isinstance(e, int) and isinstance(a, int):  # counts, nodes, days: exact
        if e != a:
            out.append(Difference(path, e, a, "differs"))
        return
    if not math.isclose(float(e), float(a), rel_tol=rtol, abs_tol=atol):
        out.append(Difference(path, e, a, f"|Δ| {abs(float(e) - float(a)):.3g} > tolerance"))
