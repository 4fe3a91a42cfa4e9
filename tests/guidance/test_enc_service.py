"""The service reads ENC cells in service.charts against the boat's draft (the config's boat
section, passed as GuidanceService(depth=...)), as plan does."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from usv_guidance.scenario import mission_from_scenario, parse_scenario
from usv_guidance.scenario.charts import chart_land
from usv_guidance.scenario.enc import DepthRules
from usv_guidance.testing.inmemory import fly_in_memory

CELL = Path(__file__).resolve().parents[1] / "data" / "enc" / "harbour.000"
AREA_1_2M, BANK_0_1M = [-300.0, 300.0], [300.0, 0.0]  # [n, e] m (tests/data/enc/make_cells.py)


@pytest.mark.parametrize(("depth", "area_blocked"), [(None, False),
                                                     (DepthRules(draft_m=1.5), True)])
def test_the_service_map_has_the_water_too_shallow_for_the_boat(depth, area_blocked) -> None:
    sc = parse_scenario({"origin": {"lat": 60.2, "lon": 21.5}, "start": [0.0, -800.0],
                         "goal": [0.0, -740.0]}, source="harbour")
    # Read once first (pyogrio imported, the cache filled): the mock runs as fast as it can,
    # and a first read in the service's thread would outlast the flight's sim-time budget.
    chart_land([CELL], (60.2, 21.5), np.zeros((1, 2)), 0.0, depth)
    seen: list = []
    flight = fly_in_memory(
        sc, lambda svc: svc.run(), max_sim_s=300.0, charts=(str(CELL),),
        service_kwargs={"mission": mission_from_scenario(sc), "set_guided": True, "arm": True,
                        "depth": depth},
        hooks=(lambda link, svc: seen.append(svc.connection.obstacles),))
    assert flight.report.reached
    obstacles = seen[-1]
    assert bool(obstacles.contains(np.array(BANK_0_1M)))
    assert bool(obstacles.contains(np.array(AREA_1_2M))) is area_blocked

