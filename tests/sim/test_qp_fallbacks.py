"""The LMPC's QPs that DAQP fails are counted per traversal, per day and per run."""

from __future__ import annotations

from controllers.lmpc import LMPC
from sim.config import RunConfig
from sim.engine import run
from sim.quality import day_quality_of, run_quality
from sim.results import to_dict
from tests.worlds import TINY_WORLD


def test_every_qp_daqp_failed_is_counted_on_its_traversal(monkeypatch) -> None:
    calls, failed = [0], [0]
    real = LMPC._daqp_iteration

    def every_40th_fails(self: LMPC) -> bool:  # and those DAQP fails itself
        calls[0] += 1
        ok = calls[0] % 40 != 0 and real(self)
        failed[0] += not ok
        return ok

    monkeypatch.setattr(LMPC, "_daqp_iteration", every_40th_fails)
    cfg = RunConfig(days=1, seed=3, world=TINY_WORLD, level0={"qp_solver": "daqp"})
    result = run(cfg)
    per_traversal = [t.qp_fallbacks for d in result.days for v in d.vehicles for t in v.traversals]
    assert sum(per_traversal) == failed[0] >= calls[0] // 40 > 0
    assert to_dict(result)["summary"]["qp_fallbacks"] == sum(per_traversal)
    days = [day_quality_of(d, cfg) for d in result.days]
    assert run_quality(days)["qp_fallbacks"] == sum(per_traversal)
