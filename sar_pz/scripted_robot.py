"""A scripted robot: shortest paths through the information points in order, then to the
victims, optionally steering around every hazard it has been told of.

It is not a learner: it shows what the world and its informants offer (the paper's two greedy
routes come out of it: 24 steps through three fires when it ignores what it hears, 26 steps and
no collision when it listens), and it is a reference for tests.
"""

from __future__ import annotations

from typing import Any, Iterable

from sar_pz.scenarios import Scenario, shortest_path
from sar_pz.world import COLLECT_FIRST, INFO_TYPES, MOVE_DELTAS, SAVE

Cell = tuple[int, int]


class ShortestPathRobot:
    """Plans with breadth-first search on the scenario's map (ditches known, hazards not).

    `listen=True`: cells reported as hazards are avoided whenever a route around them exists.
    Feed it what it hears with `hear(facts)`.
    """

    def __init__(self, scenario: Scenario, listen: bool = True) -> None:
        self.scenario = scenario
        self.listen = listen
        self.told_hazards: set[Cell] = set()

    def reset(self) -> None:
        self.told_hazards = set()

    def hear(self, facts: Iterable[dict]) -> None:
        """Take in grounded facts (``{"cell", "category"}``); `clear` retracts a hazard."""
        for fact in facts:
            cell = tuple(fact["cell"])
            if fact["category"] == "hazard":
                self.told_hazards.add(cell)
            elif fact["category"] == "clear":
                self.told_hazards.discard(cell)

    def act(self, observation: dict[str, Any]) -> int:
        """The next action for a robot observation of `sar_pz.env`."""
        sc = self.scenario
        here = (int(observation["position"][0]), int(observation["position"][1]))
        held = int(observation["information"].sum())
        if held < len(sc.info_order):
            kind = sc.info_order[held]
            goal = sc.info_points[kind]
            if here == goal:
                return COLLECT_FIRST + INFO_TYPES.index(kind)
        else:
            saved = observation["victims_saved"]
            goals = [v for k, v in enumerate(sc.victims) if not saved[k]]
            if here in goals:
                return SAVE
            goal = min(goals, key=lambda g: len(self._path(here, g) or [0] * 10**6))
        path = self._path(here, goal)
        if path is None or len(path) < 2:
            return SAVE  # nowhere to go: a wrong action rather than a fatal move
        step = (path[1][0] - here[0], path[1][1] - here[1])
        return MOVE_DELTAS.index(step)

    def _path(self, src: Cell, dst: Cell) -> list[Cell] | None:
        avoid = self.told_hazards - {dst} if self.listen else set()
        path = shortest_path(self.scenario, self.scenario.ditches | avoid, src, dst)
        return path if path is not None else shortest_path(self.scenario, self.scenario.ditches, src, dst)
