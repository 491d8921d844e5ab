"""The rest of a task from a place in its program: what a re-assessment during execution
simulates.

While a task runs, the robot is somewhere inside it: a stack of script frames, each at a
body entry (its program counter) with some of its step budget spent. The rest of the task
from there is itself a task, written here as *continuation scripts* that every engine
(reference, vectorized, exact) runs unchanged:

- the innermost frame's continuation is its script's body behind one jump, ``(if true (goto
  k))``, to the entry after the one that just finished, so that a later ``IF φ GOTO n``
  still reaches every entry of the original body (targets shift by one);
- every outer frame's continuation first calls the continuation of the frame inside it (the
  call in progress), then jumps to the entry after that call (targets shift by two).

Each continuation keeps its script's Σ, failure states, goal and the step budget left;
its Π and Ω are true (the script has started). Simulating the outermost one from the
observed state gives P(success from here), the remaining time and the remaining failure
locations, which :func:`original_path` writes back in the original task's labels.

What does not carry over: under monitor semantics, the culprits of failures before the
observation (a later failure caused by an earlier unmet literal is located right, but its
root cause is the step that could not start); the depth bound of a recursive script counts
from the continuation; a retry's attempt number restarts.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, replace

from selfassess.assess.engines.interpreter import call_label, step_label, task_label
from selfassess.domains.model import TRUE, Call, Domain, Goto, Script, Step

PREFIX = "rest-of-"
_LABEL = re.compile(r"^(\d+):(.*?)(?:#(\d+))?$")


@dataclass(frozen=True)
class Frame:
    """A script activation in progress: ``pc`` is the 0-based body entry that was just
    executed (for an outer frame, the call in progress), ``steps`` the body entries executed
    so far, that one included, and ``tries`` how often each entry (0-based) was executed in
    this activation so far (a GOTO loop's attempts; an entry left out ran once, or not)."""

    script: Script
    args: tuple[str, ...]
    pc: int
    steps: int
    tries: tuple[tuple[int, int], ...] = ()

    def attempts(self, entry: int) -> int:
        """How often ``entry`` ran in this activation before the continuation (0 or more)."""
        given = dict(self.tries)
        if entry in given:
            return given[entry]
        return 1 if entry == self.pc else 0


@dataclass(frozen=True)
class Continuation:
    """The rest of a task as a script of a domain that holds its continuation scripts."""

    script: Script
    args: tuple[str, ...]
    domain: Domain
    frames: tuple[Frame, ...]


def _shifted(body: tuple[Step, ...], by: int) -> list[Step]:
    return [replace(s, target=s.target + by) if isinstance(s, Goto) else s for s in body]


def _rest(frame: Frame, inner: Script | None) -> Script:
    """The continuation of one frame: ``inner`` is the continuation of the frame inside it
    (None for the innermost)."""
    s = frame.script
    if not 0 <= frame.pc < len(s.body):
        raise ValueError(f"frame of '{s.name}' at entry {frame.pc + 1} of {len(s.body)}")
    pos = s.body[frame.pc].pos
    head: list[Step] = []
    if inner is not None:
        call = s.body[frame.pc]
        if not isinstance(call, Call):
            raise ValueError(f"entry {frame.pc + 1} of '{s.name}' is no call")
        head.append(Call(inner.name, call.args, pos))
    shift = len(head) + 1
    after = frame.pc + 1  # 0-based entry after the one in progress
    if after < len(s.body):
        head.append(Goto(TRUE, after + 1 + shift, pos))
        body: tuple[Step, ...] = (*head, *_shifted(s.body, shift))
    else:  # it was the last entry: only the call in progress is left, then the end
        body = tuple(head)
    # The entries of the head run first and are not the original's: the budget left after
    # them is what the frame had left.
    budget = s.max_steps - frame.steps + len(head)
    # The name says all the body depends on (where the frame is, its budget, the call in
    # progress), so an evaluator's caches, keyed by name, hold across continuations.
    tag = hashlib.sha256(f"{frame.pc}/{frame.steps}/{inner.name if inner else ''}".encode())
    return replace(s, name=f"{PREFIX}{s.name}-{tag.hexdigest()[:10]}", pre=TRUE,
                   operating=TRUE, body=body, max_steps=max(budget, 1), max_depth=None)


def continuation(domain: Domain, frames: tuple[Frame, ...]) -> Continuation:
    """The rest of the task whose frames are ``frames`` (outermost first), as a script of
    a copy of ``domain`` that holds the continuation scripts."""
    if not frames:
        raise ValueError("no frames: the task has not started")
    scripts = dict(domain.scripts)
    inner: Script | None = None
    for depth in range(len(frames) - 1, -1, -1):
        inner = _rest(frames[depth], inner)
        scripts[inner.name] = inner
    assert inner is not None
    return Continuation(inner, frames[0].args, replace(domain, scripts=scripts), frames)


def original_path(cont: Continuation, path: tuple[str, ...]) -> tuple[str, ...]:
    """A location of the continuation's runs in the original task's labels: the frames'
    own path from the task down, then the step inside the innermost frame that was reached.
    ``path[0]`` is the continuation's root label, which stands for the task's."""
    out: list[str] = []
    rest = list(path[1:])
    for depth in range(len(cont.frames)):
        shift = 2 if depth < len(cont.frames) - 1 else 1
        seg = rest.pop(0) if rest else None
        if seg is None or seg == "end":
            out.extend([seg] if seg else [])
            return _with_frames(cont, depth, out)
        m = _LABEL.match(seg)
        if m is None:
            out.append(seg)
            return _with_frames(cont, depth, out + rest)
        index, text = int(m.group(1)), m.group(2)
        if depth < len(cont.frames) - 1 and index == 1:
            continue  # the call in progress: its frame's label follows from the frames
        entry = index - shift - 1
        attempt = int(m.group(3) or 1) + cont.frames[depth].attempts(entry)
        out.append(step_label(entry, text, attempt))
        return _with_frames(cont, depth, out + rest)
    return _with_frames(cont, len(cont.frames) - 1, out)


def _with_frames(cont: Continuation, depth: int, tail: list[str]) -> tuple[str, ...]:
    """The path of frames 0..depth (the task's label, then each call in progress) + tail."""
    frames = cont.frames
    root = frames[0]
    labels = [task_label(root.script.name, root.args)]
    for k in range(depth):
        f, inner = frames[k], frames[k + 1]
        labels.append(step_label(f.pc, call_label(inner.script.name, inner.args),
                                 f.attempts(f.pc)))
    return (*labels, *tail)
