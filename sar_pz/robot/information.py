"""Information space M: the information types the mission needs, their priorities and the
order in which they must be collected (the paper: X victim details, Y navigation routes,
Z environmental hazards, in that order)."""

from __future__ import annotations

from dataclasses import dataclass

from sar_pz.scenarios import INFO_TYPES, Scenario


@dataclass(frozen=True)
class InformationSpace:
    """The required order (highest priority first), what each type means, where it is."""

    order: tuple[str, ...]
    meaning: dict[str, str]
    points: dict[str, tuple[int, int]]

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> "InformationSpace":
        return cls(tuple(scenario.info_order), dict(scenario.info_meaning), dict(scenario.info_points))

    def priority(self, kind: str) -> int:
        """0 for the first type to collect, 1 for the next, ...; unknown types raise KeyError."""
        if kind not in self.order:
            raise KeyError(f"{kind!r} is not in the information space {self.order}")
        return self.order.index(kind)

    def next_type(self, held: int) -> str | None:
        """The type to collect after holding the first `held` ones (None when complete)."""
        return self.order[held] if held < len(self.order) else None

    def collect_action(self, kind: str) -> int:
        """The primitive action that collects `kind` (4 + its index among X, Y, Z, A, B, C)."""
        return 4 + INFO_TYPES.index(kind)
