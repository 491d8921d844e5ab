"""The options the executive's calls take, as the types that name their choices, and the
few facts the commands offer as choices: one place, so that the CLI and the public API spell
them alike.

Light on purpose: the types are for the type checker (the commands name them in quotes),
so that a command reads its options (and refuses a bad one) before anything is loaded.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Literal, TypeAlias

from selfassess.assess.kit import KIT as KIT
from selfassess.domains import notices

if TYPE_CHECKING:
    from selfassess.assess.engines.interpreter import Mode as Mode
    from selfassess.assess.model.pooling import Pooling as Pooling
    from selfassess.assess.registry import EngineName as EngineName
    from selfassess.executive.candidates import Grounder as Grounder
    from selfassess.executive.candidates import Method as Method
    from selfassess.executive.candidates import Optimize as Optimize

By: TypeAlias = Literal["success", "time", "deadline", "reward"]
Recover: TypeAlias = Literal["none", "replan"]
Backend: TypeAlias = Literal["drake", "standin"]
BACKENDS: tuple[Backend, ...] = ("drake", "standin")
# The embedded experiences, by the names --db and experience= take (read-only): the keys of
# selfassess.assess.experience.loading.EMBEDDED, which a test holds this to.
EMBEDDED_NAMES: tuple[str, ...] = ("default", "arena", "standin")


def on_notice(hook: Callable[[str], None]) -> None:
    """Where the experience store says what it did on the user's behalf (a database created
    or migrated): the CLI prints it on standard error."""
    notices.hook = hook
