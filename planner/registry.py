"""The planning engines selfassess knows by name, and what each honours (action costs, top-k
plans, a timeout of its own); any other installed unified-planning engine is taken by its
name too (:func:`selfassess.planner.engines.engine_spec`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class EngineSpec:
    """A planning engine: its unified-planning name, parameters and what it honours."""

    name: str
    up_name: str
    package: str
    params: tuple[tuple[str, Any], ...] = ()
    costs: bool = False
    topk: bool = False
    timeout: bool = True  # takes a timeout of its own (else the worker's limit alone)
    about: str = ""


ENGINES: dict[str, EngineSpec] = {
    spec.name: spec for spec in (
        EngineSpec("pyperplan", "pyperplan", "up-pyperplan",
                   (("search", "gbf"), ("heuristic", "hff")), timeout=False,
                   about="greedy best-first search with hFF (no action costs)"),
        EngineSpec("fast-downward", "fast-downward", "up-fast-downward",
                   about="LAMA-first, satisficing (ignores action costs)"),
        EngineSpec("fast-downward-opt", "fast-downward-opt", "up-fast-downward", costs=True,
                   about="A* with an admissible heuristic: cost-optimal"),
        EngineSpec("symk", "symk", "up-symk", costs=True, topk=True,
                   about="symbolic search: top-k plans by cost"),
        EngineSpec("symk-opt", "symk-opt", "up-symk", costs=True, topk=True,
                   about="symbolic search, cost-optimal"),
    )
}
DEFAULT_ENGINE = "pyperplan"
