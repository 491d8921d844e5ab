"""Where the experience store says what it did on the user's behalf (a database created or
migrated): nowhere by default; the CLI sets :data:`hook` to say it on standard error.

A module of its own, with no imports, so that the CLI can set the hook before every command
without importing the store (and numpy with it): a misspelt task is refused before either
is loaded.
"""

from __future__ import annotations

from collections.abc import Callable


def _say_nothing(message: str) -> None:
    """The default hook: a library user hears nothing."""


hook: Callable[[str], None] = _say_nothing
