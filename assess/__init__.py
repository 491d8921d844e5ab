"""Learning from experience, simulating tasks, and scoring them.

In rooms: ``experience/`` (observations, statistics, the stores), ``model/`` (the learned
model), ``engines/`` (the simulators behind one interface), ``reports/`` (assessments,
figures, comparisons) and ``training/`` (protocols, the stand-in world).

The public entry point is :func:`assess` (:mod:`selfassess.assess.scoring`): from a
problem's initial state, simulate a task (an action, a script or a plan) over the model
learned from the given experience (by the vectorized engine, or by the reference
interpreter), and summarise the runs into an :class:`Assessment`.

The names below are imported when first used (PEP 562), so that importing a module of this
package, or a command that never simulates, does not import numpy and the engines.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from selfassess.assess.engines.interpreter import MODES, Mode
    from selfassess.assess.experience.loading import Experience, load_experience
    from selfassess.assess.model.learned import LearnedModel
    from selfassess.assess.reports.report import Assessment
    from selfassess.assess.scoring import ENGINES, Scored, assess, require_estimates

__all__ = ["ENGINES", "MODES", "Assessment", "Experience", "LearnedModel", "Mode",
           "Scored", "assess", "load_experience", "require_estimates"]

_HOME = {"ENGINES": "scoring", "Scored": "scoring", "assess": "scoring",
         "require_estimates": "scoring", "MODES": "engines.interpreter",
         "Mode": "engines.interpreter", "Assessment": "reports.report",
         "Experience": "experience.loading", "load_experience": "experience.loading",
         "LearnedModel": "model.learned"}


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value
    return value
