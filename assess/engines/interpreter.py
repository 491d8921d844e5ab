"""The reference interpreter of Algorithm 1, in both semantics of docs/reference/semantics.md.

It runs a task (an action or a script, or a plan as an anonymous script) against a
:class:`World`: the learned-model world samples outcomes and durations from experience; a
physical world (a simulator, a robot) executes them and reports the state it observed. It is
the executable specification: every other engine must agree with it.

- ``strict`` (Algorithm 1): a primitive whose success conditions are not met fails every
  enclosing script at once.
- ``monitor`` (section III-D): execution goes on while the next step's Π and Ω hold; a script
  whose own Σ does not hold at its end fails there. The run reports both where execution
  stopped and the root cause, the earlier step whose unmet success literal was needed.

A location is a path of trace labels, ``fetch(robot, screw1, caddy) / 5:pickup(robot,
screw1)``, so that two calls of the same script in one body are different locations; a body
entry executed again in the same activation of its script (a GOTO loop) is told apart by its
attempt, ``4:grasp(robot, screw1)#2``.

In both semantics a step whose Π or Ω does not hold ends the whole run at that step, however
deep: no later step of any caller runs. A run that reaches a step bound stops at the looping
script; its root cause is the step whose failure kept the loop going (:func:`loop_atoms`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol
from typing import Literal as Lit

from selfassess.assess.experience.observation import Observation, now_iso
from selfassess.domains.model import (
    Action,
    Atom,
    Call,
    Conj,
    Dnf,
    Domain,
    Goto,
    Literal,
    Script,
    action_atoms,
    apply,
    binding_of,
    dnf_holds,
    ground_conj,
    ground_dnf,
)

Mode = Lit["strict", "monitor"]
MODES: tuple[Mode, ...] = ("strict", "monitor")
Path = tuple[str, ...]
END = "end"


@dataclass(frozen=True)
class Outcome:
    """What executing one primitive did: the state after it, its duration, and the result
    of each success group (with the failure mode seen, if any)."""

    state: frozenset[Atom]
    duration: float
    groups_ok: tuple[bool, ...]
    modes: tuple[str | None, ...]

    @property
    def success(self) -> bool:
        """Whether every success group was achieved."""
        return all(self.groups_ok)


class World(Protocol):
    """Where primitives run: a learned model, a simulator or a robot."""

    def execute(self, action: Action, args: tuple[str, ...], state: frozenset[Atom],
                path: str) -> Outcome:
        """Execute ``action(args)`` from ``state`` (its Π and Ω hold) and report what
        happened."""
        ...


@dataclass
class Node:
    """A node of the action trace τ."""

    label: str
    status: str = "success"
    reason: str | None = None
    duration: float = 0.0
    outcome: str | None = None
    children: list[Node] = field(default_factory=list)


@dataclass(frozen=True)
class Run:
    """One execution of a task: Algorithm 1's (outcome, duration, final state, trace), plus
    where it stopped and the root cause when it failed."""

    success: bool
    duration: float
    state: frozenset[Atom]
    trace: Node
    stop: Path | None
    root: Path | None
    reason: str | None


def location(path: Path | None) -> str:
    """A path as text: ``assemble(robot, caddy) / 1:fetch(robot, screw1, caddy)``."""
    return " / ".join(path) if path else "success"


@dataclass
class _Fail:
    """Why a call failed; ``started`` is False when its Π or Ω did not hold; ``fatal``
    when the whole run ends (a bound reached, or a step below that could not start)."""

    stop: Path
    root: Path
    reason: str
    started: bool
    fatal: bool = False


Target = Action | Script


def call_label(name: str, args: tuple[str, ...]) -> str:
    """``name(a, b)``: how the paper writes a call."""
    return f"{name}({', '.join(args)})"


def task_label(name: str, args: tuple[str, ...]) -> str:
    """The root label of a task's trace: its call, or a plan's own name (``plan:FILE``)."""
    return name if name.startswith("plan:") else call_label(name, args)


def step_label(pc: int, call: str, attempt: int = 1) -> str:
    """The trace label of body entry ``pc`` (0-based) calling ``call``, executed for the
    ``attempt``-th time in its script's activation: ``4:grasp(robot, screw1)``, and from the
    second time on ``4:grasp(robot, screw1)#2``."""
    return f"{pc + 1}:{call}" if attempt == 1 else f"{pc + 1}:{call}#{attempt}"


def loop_atoms(script: Script, binding: dict[str, str]) -> frozenset[Atom]:
    """The ground atoms the script's ``IF φ GOTO n`` conditions test. When a run reaches the
    step bound, its root cause is the earliest-blamed unmet literal on one of these atoms:
    the failure, never healed, that kept the loop going."""
    return frozenset(lit.atom for step in script.body if isinstance(step, Goto)
                     for conj in ground_dnf(step.condition, binding) for lit in conj)


def failure_text(action: Action, ok: tuple[bool, ...],
                 modes: tuple[str | None, ...]) -> list[str]:
    """Each failed group as text: its failure mode, and the group where there are several."""
    out = []
    for g, good, mode in zip(action.groups, ok, modes, strict=True):
        if good:
            continue
        what = mode or "no known failure mode"
        out.append(what if len(action.groups) == 1 else f"{what} (group {g.name})")
    return out


def unmet(dnf: Dnf, state: frozenset[Atom]) -> Conj:
    """The unmet literals of the disjunct closest to holding (fewest unmet, then first)."""
    best: Conj | None = None
    for conj in dnf:
        missing = tuple(lit for lit in conj if not lit.holds(state))
        if best is None or len(missing) < len(best):
            best = missing
    return best or ()


class Interpreter:
    """Runs tasks against a world. ``record`` receives each primitive's observation as it
    finishes (execution on a real world); the learned-model world passes none."""

    def __init__(self, domain: Domain, world: World, *, mode: Mode = "strict",
                 record: Callable[[Observation], None] | None = None,
                 source: str = "simulation", episode: str | None = None,
                 tag: str = "train") -> None:
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; valid: {', '.join(MODES)}")
        self.domain = domain
        self.world = world
        self.mode = mode
        self.record = record
        self.source = source
        self.episode = episode
        self.tag = tag
        self._culprit: dict[Literal, Path] = {}
        self._state: frozenset[Atom] = frozenset()

    @property
    def state(self) -> frozenset[Atom]:
        """The state the last primitive left the world in (read-only): where a run that was
        interrupted from its ``record`` callback stands."""
        return self._state

    def run(self, target: Target, args: tuple[str, ...], state: frozenset[Atom]) -> Run:
        """Execute ``target(args)`` from ``state``."""
        self._culprit = {}
        self._state = state
        label = task_label(target.name, args)
        node = Node(label)
        fail = self._call(target, args, (label,), node, [])
        return Run(fail is None, node.duration, self._state, node,
                   fail.stop if fail else None, fail.root if fail else None,
                   fail.reason if fail else None)

    # --- shared -----------------------------------------------------------------------------
    def _check_start(self, target: Target, args: tuple[str, ...], path: Path) -> _Fail | None:
        b = binding_of(target.params, args)
        for what, dnf in (("pre-condition", target.pre), ("operating condition",
                                                          target.operating)):
            g = ground_dnf(dnf, b)
            if not dnf_holds(g, self._state):
                missing = unmet(g, self._state)
                text = ", ".join(map(str, missing))
                return _Fail(path, self._root_of(missing, path), f"{what} not met: {text}",
                             started=False)
        return None

    def _root_of(self, missing: Conj, here: Path) -> Path:
        # The earliest-blamed of the unmet literals: the first thing that went wrong.
        for lit, root in self._culprit.items():
            if lit in missing:
                return root
        return here

    def _set_state(self, state: frozenset[Atom]) -> None:
        self._state = state
        healed = [lit for lit in self._culprit if lit.holds(state)]
        for lit in healed:
            del self._culprit[lit]

    def _blame(self, intended: Conj, root: Path) -> None:
        for lit in intended:
            if not lit.holds(self._state):
                self._culprit.setdefault(lit, root)

    def _call(self, target: Target, args: tuple[str, ...], path: Path, node: Node,
              stack: list[str]) -> _Fail | None:
        fail = self._check_start(target, args, path)
        if fail is None:
            if isinstance(target, Action):
                fail = self._primitive(target, args, path, node)
            else:
                fail = self._script(target, args, path, node, stack)
        if fail is not None:
            node.status, node.reason = "failure", fail.reason
        return fail

    # --- primitives ---------------------------------------------------------------------------
    def _primitive(self, action: Action, args: tuple[str, ...], path: Path,
                   node: Node) -> _Fail | None:
        before = self._state
        out = self.world.execute(action, args, before, location(path))
        b = binding_of(action.params, args)
        self._set_state(out.state)
        node.duration = out.duration
        if self.record is not None:
            relevant = action_atoms(action, b)
            self.record(Observation(action.name, args, before & relevant, out.state & relevant,
                                    out.duration, now_iso(), self.source, location(path),
                                    self.episode, self.tag))
        if out.success:
            node.outcome = "success"
            return None
        failed = ", ".join(failure_text(action, out.groups_ok, out.modes))
        node.outcome = f"failure: {failed}"
        self._blame(ground_conj(action.effects, b), path)
        return _Fail(path, path, f"success condition not met: {failed}", started=True)

    # --- scripts ----------------------------------------------------------------------------
    def _script(self, script: Script, args: tuple[str, ...], path: Path, node: Node,
                stack: list[str]) -> _Fail | None:
        if script.max_depth is not None and stack.count(script.name) >= script.max_depth:
            return _Fail(path, path, f"depth bound ({script.max_depth}) reached",
                         started=True, fatal=True)
        b = binding_of(script.params, args)
        inner = [*stack, script.name]
        pc = steps = 0
        tries: dict[int, int] = {}  # executions of each body entry in this activation
        last: _Fail | None = None
        while pc < len(script.body):
            steps += 1
            if steps > script.max_steps:
                return _Fail(path, self._loop_root(script, b, last, path),
                             f"step bound ({script.max_steps}) reached", started=True,
                             fatal=True)
            step = script.body[pc]
            if isinstance(step, Goto):
                jump = dnf_holds(ground_dnf(step.condition, b), self._state)
                pc = step.target - 1 if jump else pc + 1
                continue
            tries[pc] = tries.get(pc, 0) + 1
            fail = self._step(step, b, path, pc, tries[pc], node, inner)
            pc += 1
            if fail is None:
                continue
            last = fail
            if self.mode == "strict" or fail.fatal or not fail.started:
                # This script did start: to its caller it failed while running. A step that
                # could not start ends the whole run, in both semantics: fatal from here up.
                return _Fail(fail.stop, fail.root, fail.reason, True,
                             fail.fatal or not fail.started)
        return self._finish(script, b, path, last)

    def _loop_root(self, script: Script, b: dict[str, str], last: _Fail | None,
                   here: Path) -> Path:
        # The earliest-blamed unmet literal the loop's GOTOs test; else the last failed step
        # of this activation; else, with nothing failed, the looping script itself.
        tested = loop_atoms(script, b)
        for lit, root in self._culprit.items():
            if lit.atom in tested:
                return root
        return last.root if last else here

    def _step(self, step: Call, b: dict[str, str], path: Path, pc: int, attempt: int,
              node: Node, stack: list[str]) -> _Fail | None:
        args = tuple(b.get(a, a) for a in step.args)
        target: Target = self.domain.actions.get(step.name) or self.domain.scripts[step.name]
        child = Node(step_label(pc, call_label(step.name, args), attempt))
        node.children.append(child)
        fail = self._call(target, args, (*path, child.label), child, stack)
        node.duration += child.duration
        if fail is not None and isinstance(target, Script) and fail.started \
                and not fail.fatal:
            self._blame(ground_conj(target.effect, binding_of(target.params, args)), fail.root)
        return fail

    def _finish(self, script: Script, b: dict[str, str], path: Path,
                last: _Fail | None) -> _Fail | None:
        effect = ground_conj(script.effect, b)
        if self.mode == "strict":
            # Algorithm 1, line 29: a script that ran to its end applies its Σ.
            self._set_state(apply(self._state, effect))
        missing = tuple(lit for lit in effect if not lit.holds(self._state))
        if not missing and script.goal is not None and not dnf_holds(script.goal, self._state):
            missing = unmet(script.goal, self._state)
            what = "goal"
        else:
            what = "success condition"
        if not missing:
            return None
        end = (*path, END)
        root = self._root_of(missing, last.root if last else end)
        return _Fail(end, root, f"{what} not met at the end: {', '.join(map(str, missing))}",
                     started=True)


RUNS_SCHEMA = "selfassess.run/1"


@dataclass(frozen=True)
class RunRecord:
    """What one execution of a task came to: the unit both sides of a comparison count."""

    task: str
    success: bool
    duration: float
    failure_location: str
    root_cause: str

    @classmethod
    def of(cls, task: str, run: Run) -> RunRecord:
        """The record of a run of the interpreter."""
        return cls(task, run.success, run.duration, location(run.stop), location(run.root))

    def to_json(self) -> dict[str, Any]:
        """One line of a runs file (docs/reference/json.md)."""
        return {"schema": RUNS_SCHEMA, "task": self.task, "success": self.success,
                "duration": self.duration, "failure_location": self.failure_location,
                "root_cause": self.root_cause}
