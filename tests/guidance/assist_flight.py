"""AUTO-assist flights on the mock over memory: the api's missions (circles, polygons, a
DO_CHANGE_SPEED, an RTL), uploaded by the mission protocol, assisted (arm + AUTO) to the end by
the shared in-memory runner; the :class:`~usv_guidance.testing.inmemory.Flight` gives reached,
hull contacts on the mock's truth, the distance flown, the records."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from usv_guidance.api.assist_flight import MISSIONS as ALL_MISSIONS
from usv_guidance.api.assist_flight import AssistMission, upload_to_core
from usv_guidance.testing.inmemory import Flight, fly_in_memory

WALL_TIMEOUT_S = 120
MISSIONS = ALL_MISSIONS[:3]  # the chart's is flown over UDP (tests/api)


def fly_assist(mission: AssistMission, *, with_obstacles: bool = True, max_sim_s: float = 400.0,
               hooks: Sequence[Any] = (), **service: Any) -> Flight:
    """Upload ``mission`` and assist it to its end (``with_obstacles`` False: the obstacles
    are neither in the water nor given to the service, the baseline)."""
    scenario = mission.scenario(with_obstacles)

    async def assist(svc: Any) -> Any:
        async with svc:
            return await svc.assist(obstacles=scenario.obstacles, arm=True, auto=True)

    return fly_in_memory(scenario, assist, hooks=hooks, max_sim_s=max_sim_s,
                         wall_timeout_s=WALL_TIMEOUT_S,
                         prepare=lambda link: upload_to_core(link.autopilot, mission), **service)
