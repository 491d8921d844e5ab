"""A run's events drawn as one self-contained page, ``run.html``.

The events are those ``selfassess execute --events FILE`` writes and ``selfassess run``
leaves in its ``events.jsonl`` (schema ``selfassess.event/1``): after every action, P(success
from here) and the expected finish, with the deviations it raised. ``selfassess run`` draws
its own; ``selfassess timeline`` draws any events file.
"""

from __future__ import annotations

import os
from typing import Any

from selfassess.domains.errors import ExperienceError, Position

EVENT = "selfassess.event/1"
SWITCH = "selfassess.switch/1"


def read_events(path: str) -> list[dict[str, Any]]:
    """The events of a JSON Lines events file, each checked against its schema; the first
    bad line is an error at its ``file:line:col``."""
    from selfassess import schemas
    from selfassess.assess.experience.observation import json_lines

    out: list[dict[str, Any]] = []
    for pos, rec in json_lines(path, "events file"):
        if isinstance(rec, dict) and rec.get("schema") == SWITCH:
            # A switch to another plan (--recover replan): the new plan's events follow,
            # from its step 0, and are drawn as a section of their own.
            schemas.validate(SWITCH, rec, pos)
            continue
        schemas.validate(EVENT, rec, pos)
        if not out and rec["step"] != 0:
            raise ExperienceError(f"the first event is step {rec['step']}: an episode's "
                                  "events start at step 0 (is the file cut at its head?)",
                                  pos)
        out.append(rec)
    if not out:
        raise ExperienceError("the events file holds no events", Position(path, 1, 1))
    return out


def write_page(events_path: str, out_dir: str) -> str:
    """Draw the events at ``events_path`` into ``out_dir``; returns the page's path."""
    from selfassess.assess.reports.figures import write_run_page

    events = read_events(events_path)
    os.makedirs(out_dir, exist_ok=True)
    return write_run_page(events, out_dir, f"{len(events)} events from {events_path}")[-1]
