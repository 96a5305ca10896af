"""The typed result model of an engine run, independent of any service.

The records are plain dataclasses of floats, ints, strings and numpy arrays, cheap to build
in the hot loops; their annotations are the one schema. :func:`plain` serialises any of them
through pydantic (numpy to lists and numbers, NaN/inf to null, properties marked
``computed_field`` included): results.json, the database's JSON columns and the API all
take their data from it, so a field added to a record appears in each. The records are also
the one declaration of each field by name and type: :func:`fields_of` (and :func:`totals_of`
for a day's totals over its vehicles) lists them for the store's rows (``app/db/store.py``)
and the API's response models (``app/schemas/records.py``), which derive theirs from it.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import typing
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Annotated, Any, TypeVar

import numpy as np
from pydantic import Field, PlainSerializer, PlainValidator, TypeAdapter, computed_field
from pydantic.fields import ComputedFieldInfo, FieldInfo

from planners.signals import EdgeBounds, Stop

# A numpy array in a record: serialised as a (nested) list; its NaN/inf become null with the
# rest of the record's floats in pydantic's JSON mode (the one place they do)
Array = Annotated[np.ndarray, PlainValidator(np.asarray), PlainSerializer(lambda a: a.tolist())]


class MayBeNaN:
    """Marks a float that may be NaN, no value (no plan in force at a visit, no vehicle on a
    day): null in JSON like every NaN, and nullable where a schema derives from the record."""


# A float that may be NaN: the API's derived schemas declare it ``number | null``
NaNFloat = Annotated[float, MayBeNaN]

F = TypeVar("F", bound=Callable[..., Any])
_TOTALS: set[Callable[..., Any]] = set()  # the getters marked by total()


def total(fget: F) -> F:
    """Marks a property of :class:`DayResult` as a day's total over its vehicles: not in
    results.json (which has the vehicles), a column of the store's ``days`` and a field of the
    API's ``/days`` (:func:`totals_of`). Goes under ``@property``."""
    _TOTALS.add(fget)
    return fget


@functools.cache
def _adapter(tp: Any) -> TypeAdapter[Any]:
    return TypeAdapter(tp)


def plain(obj: Any, tp: Any = None, include: Collection[str] | None = None) -> Any:
    """``obj`` (a record, or a value of type ``tp``) as JSON data: NaN/inf become null.

    ``include``: only these fields of the record (the others are not serialised at all).
    """
    target: Any = type(obj) if tp is None else tp
    return json.loads(
        _adapter(target).dump_json(obj, include=None if include is None else set(include))
    )


@functools.cache
def fields_of(record: type, computed: bool = True) -> Mapping[str, Any]:
    """A record type's fields as :func:`plain` writes them, in its order: name → annotation.

    Its dataclass fields but those marked ``Field(exclude=True)``, then (``computed``) its
    ``computed_field`` properties with their return types.
    """
    hints = typing.get_type_hints(record, include_extras=True)
    out: dict[str, Any] = {}
    for f in dataclasses.fields(record):
        tp = hints[f.name]
        meta = tp.__metadata__ if typing.get_origin(tp) is Annotated else ()
        if not any(isinstance(m, FieldInfo) and m.exclude for m in meta):
            out[f.name] = tp
    if computed:
        for klass in reversed(record.__mro__):
            for name, attr in vars(klass).items():
                info = getattr(attr, "decorator_info", None)
                if isinstance(info, ComputedFieldInfo):
                    prop = info.wrapped_property
                    fget = prop.fget if isinstance(prop, property) else prop
                    out[name] = typing.get_type_hints(fget, include_extras=True)["return"]
    return MappingProxyType(out)


@functools.cache
def totals_of(record: type) -> Mapping[str, Any]:
    """A record's totals (properties marked :func:`total`), in their order: name → type."""
    out: dict[str, Any] = {}
    for name, attr in vars(record).items():
        if isinstance(attr, property) and attr.fget in _TOTALS:
            out[name] = typing.get_type_hints(attr.fget, include_extras=True)["return"]
    return MappingProxyType(out)


@dataclass
class PlanRecord:
    """One π1,i the vehicle received: at the day start or as a re-plan, with its cause.

    Written to results.json by column (nodes, soc_ref, k_ref, charge_time), stored and served
    by stop.
    """

    time: float  # s since the start of the day
    cause: str  # "day start" or the divergence reasons
    stops: Annotated[tuple[Stop, ...], Field(exclude=True)]
    served: list[int]  # customers the plan serves
    feasible: bool

    @computed_field  # type: ignore[prop-decorator]
    @property
    def nodes(self) -> list[int]:
        return [s.node for s in self.stops]

    @computed_field  # type: ignore[prop-decorator]
    @property
    def soc_ref(self) -> list[float]:
        return [s.soc_ref for s in self.stops]

    @computed_field  # type: ignore[prop-decorator]
    @property
    def k_ref(self) -> list[float]:
        return [s.k_ref for s in self.stops]

    @computed_field  # type: ignore[prop-decorator]
    @property
    def charge_time(self) -> list[float]:
        return [s.charge_time for s in self.stops]

    @computed_field  # type: ignore[prop-decorator]
    @property
    def min_soc(self) -> float:
        return min(self.soc_ref) if self.stops else math.nan


@dataclass
class Visit:
    """Arrival at a node: the plan in force (SOC_ref, k_ref) against what happened."""

    node: int
    planned_soc: NaNFloat
    planned_time: NaNFloat
    soc: NaNFloat
    time: float
    charge_time: float = 0.0  # charged here after arriving [s]


@dataclass
class Traversal:
    """One drive of a directed edge by Level 0 on the true plant."""

    day: int
    vehicle: int
    from_node: int
    to_node: int
    depart_time: float  # s since the start of the day
    alpha_true: float
    alpha_hat: float  # SA0's estimate used by this traversal's model
    soc_ref: float
    planned_time: float  # the batch plan (eq. batch): time and energy of π0 at departure
    planned_energy: float
    executed_time: float
    executed_energy: float
    arrived: bool
    deadline_violated: bool
    soc_violated: bool
    fallbacks: int
    restarts: int  # Level 0 re-plans of this edge after stalling off the node
    trace_start: int  # index into the vehicle-day trace where this traversal starts
    trace_end: int
    plan_t: Array  # the batch plan on the dt grid (time since departure) ...
    plan_soc: Array  # ... and its SOC: π0 at departure, for Fig. 5
    # speed on reaching the node (≤ stop_speed), which DM0's safe set keeps; the trace then
    # shows the vehicle at rest there. None: not arrived
    arrival_speed: float | None = None
    # the batch plan was solved without SOC_T >= SOC_ref (out of reach, or that solve failed)
    soc_relaxed: bool = False
    # the batch plan's back end (fatrop) failed and IPOPT solved it (level0.batch_solver)
    batch_fallback: bool = False
    # the batch plan came from DM0's plan cache, not a solve (level0.batch_cache)
    batch_cached: bool = False
    # LMPC QPs that DAQP failed and qpOASES solved on this edge (level0.qp_solver "daqp")
    qp_fallbacks: int = 0


@dataclass
class Trace:
    """Executed trajectory of one vehicle over one day, one row per control step.

    ``t`` is the time since the start of the day of each state; inputs a, δ are those applied
    from that state (0 at rest, charging or after the last step). ``edge_from``/``edge_to``
    name the edge being driven (-1 when not driving).
    """

    t: Array
    z: Array
    y: Array
    theta: Array
    v: Array
    soc: Array
    a: Array
    delta: Array
    edge_from: Array
    edge_to: Array
    pi0_arrival_time: Array  # per step: π0's predicted arrival time at the next node
    pi0_arrival_soc: Array  # ... and its predicted arrival SOC


@dataclass
class VehicleDay:
    """One vehicle on one day: its plans, visits, failures and trace."""

    vehicle: int
    plans: list[PlanRecord]
    visits: list[Visit]
    traversals: list[Traversal]
    customers_planned: int
    customers_served: int
    min_soc_planned: NaNFloat
    min_soc_actual: NaNFloat
    stranded: bool  # SOC reached 0: stopped for the rest of the day
    late: bool  # the daily time limit passed before it was back at the depot
    returned: bool  # back at the depot
    end_time: float
    divergences: list[str]  # every divergence SA1 reported (also in mode `never`)
    trace: Trace | None

    @computed_field  # type: ignore[prop-decorator]
    @property
    def failed(self) -> bool:
        return self.stranded or self.late or not self.returned

    @computed_field  # type: ignore[prop-decorator]
    @property
    def replans(self) -> int:
        return len(self.plans) - 1


@dataclass
class DayResult:
    """One day of the fleet: its vehicles, and its totals over them (:func:`total`)."""

    day: int
    vehicles: list[VehicleDay]
    unserved: list[int]
    unservable: list[int]
    planning_s: float  # wall time of the day's Level 1 planning (plan + re-plans)

    @property
    @total
    def customers_planned(self) -> int:
        return sum(v.customers_planned for v in self.vehicles)

    @property
    @total
    def customers_served(self) -> int:
        return sum(v.customers_served for v in self.vehicles)

    @property
    @total
    def failures(self) -> int:
        return sum(v.failed for v in self.vehicles)

    @property
    @total
    def stranded(self) -> int:
        return sum(v.stranded for v in self.vehicles)

    @property
    @total
    def replans(self) -> int:
        return sum(v.replans for v in self.vehicles)

    @property
    @total
    def min_soc_planned(self) -> NaNFloat:
        """The lowest of the vehicles' (NaN: no vehicle)."""
        return min((v.min_soc_planned for v in self.vehicles), default=math.nan)

    @property
    @total
    def min_soc_actual(self) -> NaNFloat:
        """The lowest of the vehicles' (NaN: no vehicle)."""
        return min((v.min_soc_actual for v in self.vehicles), default=math.nan)


@dataclass
class EdgeDayBounds:
    """m̂1 of one edge (see EdgeLearning for directed edges) at the end of a day, eq. (pe)."""

    day: int
    count: int
    time_lo: float
    time_hi: float
    energy_lo: float
    energy_hi: float

    @classmethod
    def of_edge(cls, day: int, model: EdgeBounds, i: int, j: int) -> EdgeDayBounds:
        """The row of edge (i, j) in SA1's model ``model``."""
        return cls(
            day,
            int(model.counts[i, j]),
            float(model.time_lo[i, j]),
            float(model.time_hi[i, j]),
            float(model.energy_lo[i, j]),
            float(model.energy_hi[i, j]),
        )


@dataclass
class EdgeLearning:
    """Per edge: every observation (T, E) with its day and vehicle, and the bounds by day.

    Keyed ``"i-j"`` with i < j (both directions are samples of one edge), or by the directed
    pair i → j when Level 1 learns directed edges (``level1.directed``).
    """

    i: int
    j: int
    observations: list[tuple[int, int, float, float]] = field(default_factory=list)
    bounds: list[EdgeDayBounds] = field(default_factory=list)


@dataclass
class Timing:
    """Wall time split: Level 0 (SA0/DM0 calls), Level 1 (SA1/DM1 calls), the rest."""

    wall_s: float = 0.0
    level0_s: float = 0.0
    level1_s: float = 0.0
    plant_s: float = 0.0
    control_steps: int = 0
    simulated_vehicle_s: float = 0.0

    @computed_field  # type: ignore[prop-decorator]
    @property
    def engine_s(self) -> float:
        return max(self.wall_s - self.level0_s - self.level1_s - self.plant_s, 0.0)

    @computed_field  # type: ignore[prop-decorator]
    @property
    def real_time_factor(self) -> float:
        return self.simulated_vehicle_s / self.wall_s if self.wall_s > 0 else math.nan


@dataclass
class WorldInfo:
    positions: Array
    kinds: list[str]
    seed: int


@dataclass
class RunResult:
    config: dict[str, Any]
    world: WorldInfo
    days: list[DayResult]
    edges: dict[str, EdgeLearning]
    timing: Timing

    def served_per_day(self) -> list[int]:
        return [d.customers_served for d in self.days]

    def planned_per_day(self) -> list[int]:
        return [d.customers_planned for d in self.days]

    def first_strand_day(self) -> int | None:
        return next((d.day for d in self.days if d.stranded), None)

    def first_failure_day(self) -> int | None:
        return next((d.day for d in self.days if d.failures), None)


def to_dict(result: RunResult) -> dict[str, Any]:
    """The whole run as JSON data (NaN/inf become null), with its summary."""
    d: dict[str, Any] = plain(result)
    d["summary"] = {
        "served_per_day": result.served_per_day(),
        "planned_per_day": result.planned_per_day(),
        "first_strand_day": result.first_strand_day(),
        "first_failure_day": result.first_failure_day(),
        # batch plans of the run solved without SOC_T >= SOC_ref (out of reach or failed)
        "soc_relaxed_traversals": sum(
            t.soc_relaxed for d in result.days for v in d.vehicles for t in v.traversals
        ),
        # batch plans solved on IPOPT after the chosen back end (fatrop) failed them
        "batch_fallback_traversals": sum(
            t.batch_fallback for d in result.days for v in d.vehicles for t in v.traversals
        ),
        # batch plans taken from DM0's plan cache instead of solved
        "batch_cached_traversals": sum(
            t.batch_cached for d in result.days for v in d.vehicles for t in v.traversals
        ),
        # LMPC QPs that DAQP failed and qpOASES solved
        "qp_fallbacks": sum(
            t.qp_fallbacks for d in result.days for v in d.vehicles for t in v.traversals
        ),
    }
    return d


def save_json(result: RunResult, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(to_dict(result), separators=(",", ":")))
    return path
