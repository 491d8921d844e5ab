"""Questions in the paper's words, answered in sentences.

"What are your expected performance measures for task fetch a large gear?" and the
introduction's three questions: how likely the robot is to complete a task, which actions
are most likely to fail, and how long it will take. The task is written either as a call,
``fetch(robot, largegear, caddy)``, or in words naming a script or action and its objects
by the names the domain and the problem give them ("How long will fetching the gearbox top
take?"); parameters nobody named are filled with the one object of their type. Every answer
says which task it understood.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

from selfassess.domains.errors import Position, TaskError, choices
from selfassess.domains.model import Atom, Param, Problem
from selfassess.domains.tasks import Task, ground_call, objects_of, parse_task
from selfassess.domains.whatif import check_atom, read_atom

if TYPE_CHECKING:
    from selfassess.assess.reports.report import Assessment

_CALL = re.compile(r"[A-Za-z][\w-]*\s*\([^()]*\)")
_WORD = re.compile(r"[A-Za-z0-9][\w-]*")
_WHAT_IF = re.compile(r"\s*(what\s+if|suppose)\b", re.IGNORECASE)
# In a what-if condition: the words that make it false, or take an object away ("there
# were no small gear", "the gripper were not open"), and the words that only frame it.
NEGATION = frozenset(["not", "no", "never", "false", "t", "none", "without", "missing", "gone",
                      "absent", "removed"])
FRAMING = frozenset(["true", "hold", "held", "holds", "isn", "wasn", "weren", "didn", "doesn",
                     "nothing"])
SOURCE = "<question>"
# The words of a question that carry no part of the task: its framing ("how likely am I to
# succeed at"), articles, pronouns, auxiliaries, prepositions and contractions' tails. A word
# after the task's verb that is none of these, nor an object or a type, cannot be placed.
FILLER = frozenset("""
a an the this that these those some any one its it i me my mine we us our you your yours
am is are was were be been being will would shall should can could may might must do does
did done doing have has had get gets getting go going gonna let please
to of for in into on onto at from by with without about over under up down off out when
while if then than and or so as after before during until
what which who where why how much many long likely likelihood likeliness chance chances
odds probability probable probably possible success successful successfully succeed
succeeds succeeding fail fails failing failure failures fault faults wrong break breaks
complete completes completing completed completion finish finishes finished finishing
done take takes taking took last lasts time times duration seconds minutes expected
expect expectation expectations estimate estimated performance measure measures most
least first step steps action actions task tasks job thing things there here
m s ll re ve d t
""".split())  # noqa: SIM905 (200 quoted words would read worse)
SUFFIXES = (("ing", ("", "e")), ("ment", ("",)), ("ed", ("", "e")), ("es", ("", "e")),
            ("s", ("",)), ("y", ("", "e")), ("ion", ("e", "")))


@dataclass(frozen=True)
class Question:
    """What was asked: which measures, about which task, and in what changed state
    ("what if ...": atoms made true or false, objects taken away)."""

    kind: str  # "all", "success", "failures" or "duration"
    task: Task
    set_atoms: tuple[Atom, ...] = ()
    unset_atoms: tuple[Atom, ...] = ()
    without: tuple[str, ...] = ()


@dataclass(frozen=True)
class _Word:
    text: str  # lower case
    col: int  # 1-based column in the question


@dataclass(frozen=True)
class _Mention:
    """A run of words that names an object, or a type (any object of it)."""

    index: int
    words: tuple[_Word, ...]
    obj: str | None
    typ: str | None

    @property
    def text(self) -> str:
        return " ".join(w.text for w in self.words)


def question_kind(text: str) -> str:
    """Which of the paper's questions ``text`` asks."""
    t = text.lower()
    if "performance" in t:
        return "all"
    if "how long" in t or "time" in t or "duration" in t:
        return "duration"
    if re.search(r"\bwhich\b|\bwhere\b|most likely to fail|\bfail", t):
        return "failures"
    if re.search(r"likel|probab|chance|succe|complet", t):
        return "success"
    return "all"


def parse_question(text: str, problem: Problem) -> Question:
    """Find the task a question is about: a call, ``fetch(robot, largegear, caddy)``, or
    words naming a script or action and its objects (see :func:`task_in_words`); after
    "What if CONDITION," the changed state it is asked in (see :func:`what_if_question`)."""
    if _WHAT_IF.match(text):
        return what_if_question(text, problem)
    kind = question_kind(text)
    m = _CALL.search(text)
    if m is None:
        return Question(kind, task_in_words(text, problem))
    try:
        return Question(kind, parse_task(m.group(0), problem, source=SOURCE))
    except TaskError as exc:  # its column counts from the call: count from the question
        col = (exc.position.col if exc.position else 1) + m.start()
        raise TaskError(exc.message, Position(SOURCE, 1, col)) from exc


def task_in_words(text: str, problem: Problem) -> Task:
    """The task a question names in words, by the names the domain and problem have.

    The verb is the first word that is a script's or an action's name, or an inflection of
    one ("fetching", "to fetch", "assembling"; "pick up" for ``pickup``). Objects are runs
    of words whose letters make an object's name ("small gear", "gearbox top"); a name
    without its number ("screw") stands for the first of the objects that differ only by
    it, which are interchangeable; a type's name ("a gear") for its one object, else an
    error lists them. Parameters nobody named are filled with the one object of their type.
    Every word after the verb must be placed; the error points at the first that is not.
    """
    words = [_Word(m.group(0).lower(), m.start() + 1) for m in _WORD.finditer(text)]
    domain = problem.domain
    found = _verb(words, [*domain.scripts, *domain.actions])
    mentions = _mentions(words, problem, skip=found[:2] if found else None)
    if found is None:
        raise _no_verb(words, mentions, domain.callables(), domain.name)
    start, length, verb = found
    target = domain.scripts.get(verb) or domain.actions[verb]
    after = start + length
    _check_placed(words[after:], [m for m in mentions if m.index >= after], problem, verb)
    args: list[str] = []
    used: set[int] = set()
    for param in target.params:
        fits = [m for m in mentions if m.index not in used and _fits(m, param.type, args,
                                                                      problem)]
        if fits:
            used.add(fits[0].index)
        args.append(_choose(fits[0] if fits else None, param, args, problem, verb,
                            words[start].col))
    for m in mentions:
        if m.index >= after and m.index not in used:
            raise TaskError(f"'{m.text}' has no place in {verb}({', '.join(args)})",
                            Position(SOURCE, 1, m.words[0].col))
    return ground_call(verb, args, problem, Position(SOURCE, 1, words[start].col))


def _stems(word: str) -> list[str]:
    """The word and the words it may inflect: fetching → fetch, assembling → assemble."""
    out = [word]
    for suffix, endings in SUFFIXES:
        if word.endswith(suffix) and len(word) > len(suffix) + 1:
            base = word[:-len(suffix)]
            out += [base + e for e in endings]
            if suffix == "ing" and len(base) > 2 and base[-1] == base[-2]:
                out.append(base[:-1])  # dropping → drop
    return out


def _verb(words: list[_Word], names: list[str]) -> tuple[int, int, str] | None:
    """(index, number of words, name) of the first callable named, longest name first."""
    known = set(names)
    for i in range(len(words)):
        for n in (3, 2, 1):
            rest = [w.text for w in words[i + 1:i + n]]
            if len(rest) != n - 1:
                continue
            for stem in _stems(words[i].text):
                for sep in ("", "-"):
                    name = sep.join([stem, *rest])
                    if name in known:
                        return i, n, name
    return None


def _key(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


def _mentions(words: list[_Word], problem: Problem, skip: tuple[int, int] | None
              ) -> list[_Mention]:
    """Objects and types named by runs of up to four words, longest run first."""
    objects = sorted(problem.objects)
    exact = {_key(o): o for o in objects}
    base: dict[str, str] = {}
    for o in objects:  # screw1, screw2: "screw" names the first
        base.setdefault(re.sub(r"\d+$", "", _key(o)), o)
    types = {_key(t): t for t in problem.domain.types}
    out: list[_Mention] = []
    i = 0
    while i < len(words):
        if skip and skip[0] <= i < skip[0] + skip[1]:
            i += 1
            continue
        for n in (4, 3, 2, 1):
            run = tuple(words[i:i + n])
            if len(run) != n or (skip and i < skip[0] < i + n):
                continue
            key = "".join(_key(w.text) for w in run)
            obj = exact.get(key) or base.get(key)
            typ = None if obj else types.get(key)
            if obj or typ:
                out.append(_Mention(i, run, obj, typ))
                i += n
                break
        else:
            i += 1
    return out


def _fits(m: _Mention, typ: str, args: list[str], problem: Problem) -> bool:
    if m.obj is not None:
        return m.obj not in args and problem.domain.is_subtype(problem.objects[m.obj], typ)
    return bool(_of_both(m, typ, args, problem))


def _of_both(m: _Mention, typ: str, args: list[str], problem: Problem) -> list[str]:
    """Objects of the mentioned type that may stand where ``typ`` is asked, not yet used."""
    assert m.typ is not None
    return [o for o in objects_of(problem, m.typ) if o not in args
            and problem.domain.is_subtype(problem.objects[o], typ)]


def _choose(m: _Mention | None, param: Param, args: list[str], problem: Problem, verb: str,
            verb_col: int) -> str:
    """The object for one parameter: the one mentioned, else the only one there is."""
    if m is not None and m.obj is not None:
        return m.obj
    pool = _of_both(m, param.type, args, problem) if m is not None else \
        [o for o in objects_of(problem, param.type) if o not in args]
    if len(pool) == 1:
        return pool[0]
    if m is not None:
        raise TaskError(f"which {m.typ} for {param.name} of '{verb}'? '{m.text}' could be "
                        f"any of: {choices(pool)}", Position(SOURCE, 1, m.words[0].col))
    raise TaskError(f"which {param.type} for {param.name} of '{verb}'? name one of: "
                    f"{choices(pool)}", Position(SOURCE, 1, verb_col))


def _check_placed(words: list[_Word], mentions: list[_Mention], problem: Problem,
                  verb: str) -> None:
    placed = {w.col for m in mentions for w in m.words}
    for w in words:
        if w.col in placed or w.text in FILLER:
            continue
        target = problem.domain.scripts.get(verb) or problem.domain.actions[verb]
        valid = sorted({o for p in target.params for o in objects_of(problem, p.type)})
        hint = _close(w.text, [*valid, *problem.domain.types])
        raise TaskError(f"cannot place '{w.text}' in a question about '{verb}' "
                        f"({', '.join(p.name + ' - ' + p.type for p in target.params)}){hint};"
                        f" objects: {choices(valid)}", Position(SOURCE, 1, w.col))


def _no_verb(words: list[_Word], mentions: list[_Mention], callables: list[str],
             domain: str) -> TaskError:
    placed = {w.col for m in mentions for w in m.words}
    unknown = next((w for w in words if w.col not in placed and w.text not in FILLER), None)
    example = "(e.g. 'fetch a large gear' or fetch(robot, largegear, caddy))"
    if unknown is None:
        return TaskError(f"no task named in the question; name one of: {choices(callables)} "
                         + example, Position(SOURCE, 1, 1))
    return TaskError(f"no task named in the question: '{unknown.text}' is no action or "
                     f"script of domain '{domain}'{_close(unknown.text, callables)}; name "
                     f"one of: {choices(callables)}", Position(SOURCE, 1, unknown.col))


def _close(word: str, names: list[str]) -> str:
    import difflib

    near = difflib.get_close_matches(word, names, n=1)
    if not near:
        near = [n for stem in _stems(word)[1:] for n in difflib.get_close_matches(stem, names, 1)]
    return f" (did you mean '{near[0]}'?)" if near else ""


def what_if_question(text: str, problem: Problem) -> Question:
    """A question asked in a changed state: "What if CONDITION [and CONDITION], QUESTION".

    A condition names an atom, as a call ("holding(robot, largegear)") or by its
    predicate's words and its objects ("the gripper were open", "the robot were at the
    caddy"), made false by a negation ("the hand were not empty"); or it takes objects
    away: "there were no small gear", "without the screws" (a type: all its objects).
    Arguments nobody named are filled with the one object of their type. After the comma
    comes an ordinary question, about the task; a what-if without one is an error.
    """
    m = _WHAT_IF.match(text)
    start = m.end() if m else 0
    comma = _comma(text, start)
    rest = text[comma + 1:] if comma >= 0 else ""
    if comma < 0 or not _WORD.search(rest):
        raise TaskError("a what-if needs a question about a task after a comma, e.g. 'What "
                        "if the gripper were open, how likely am I to fetch the large gear?'",
                        Position(SOURCE, 1, len(text.rstrip()) + 1))
    sets: list[Atom] = []
    unsets: list[Atom] = []
    without: list[str] = []
    for lo, hi in _clauses(text, start, comma):
        kind, value = _condition(text, lo, hi, problem)
        if kind == "without":
            without.append(str(value))
        else:
            (unsets if kind == "unset" else sets).append(value)  # type: ignore[arg-type]
    # The question with its condition blanked out: its columns stay the question's.
    q = parse_question(" " * (comma + 1) + rest, problem)
    return Question(q.kind, q.task, tuple(sets), tuple(unsets), tuple(without))


def _comma(text: str, start: int) -> int:
    """The first comma after ``start`` outside parentheses (a call's commas are its own)."""
    depth = 0
    for i in range(start, len(text)):
        depth += {"(": 1, ")": -1}.get(text[i], 0)
        if text[i] == "," and depth <= 0:
            return i
    return -1


def _clauses(text: str, start: int, stop: int) -> list[tuple[int, int]]:
    """The spans of the conditions between ``start`` and ``stop``, split at "and"."""
    cuts = [(m.start(), m.end()) for m in re.finditer(r"\band\b", text[start:stop], re.I)]
    spans, lo = [], start
    for a, b in cuts:
        spans.append((lo, start + a))
        lo = start + b
    return [*spans, (lo, stop)]


def _condition(text: str, lo: int, hi: int, problem: Problem) -> tuple[str, Atom | str]:
    """One what-if condition: ("set" or "unset", atom) or ("without", object or type)."""
    span = text[lo:hi]
    words = [_Word(w.group(0).lower(), lo + w.start() + 1) for w in _WORD.finditer(span)]
    if not words:
        raise TaskError("an empty what-if condition", Position(SOURCE, 1, lo + 1))
    verb = "unset" if any(w.text in NEGATION for w in words) else "set"
    call = _CALL.search(span)
    if call is not None:
        where = Position(SOURCE, 1, lo + call.start() + 1)
        try:
            atom = read_atom(call.group(0))
            check_atom(atom, problem, verb)
        except TaskError as exc:
            raise TaskError(exc.message, where) from exc
        return verb, atom
    words = _singular(words, problem)
    # The predicate's words may stand apart ("the gripper were open"): look for them among
    # the words that carry meaning, and for the objects among the rest.
    preds = list(problem.domain.predicates)
    parts = {p for name in preds for p in name.split("-")}
    content = [w for w in words if w.text in parts or w.text not in FILLER | NEGATION | FRAMING]
    found = _verb(content, preds)
    skip = {w.col for w in content[found[0]:found[0] + found[1]]} if found else set()
    mentions = _mentions([w for w in words if w.col not in skip], problem, skip=None)
    _check_condition(words, mentions, skip, problem, found is not None or verb == "unset")
    if found is None:
        if verb == "unset" and mentions:
            if len(mentions) > 1:
                extra = mentions[1].words[0]
                raise TaskError("take one object away a condition (join conditions with "
                                f"'and'): '{mentions[1].text}'", Position(SOURCE, 1, extra.col))
            return "without", _taken(mentions[0], problem)
        raise _unreadable(words, problem)
    return verb, _atom_of(found[2], content[found[0]].col, mentions, problem)


def _singular(words: list[_Word], problem: Problem) -> list[_Word]:
    """Plurals of names made singular ("small gears", "screws"), so that they name."""
    known = {_key(n) for n in [*problem.objects, *problem.domain.types,
                               *problem.domain.predicates]}
    known |= {re.sub(r"\d+$", "", k) for k in known}
    return [_Word(w.text[:-1], w.col) if w.text.endswith("s") and _key(w.text) not in known
            and _key(w.text[:-1]) in known else w for w in words]


def _taken(m: _Mention, problem: Problem) -> str:
    """What "no X" takes away: the type X names (all its objects), else the object."""
    types = {_key(t): t for t in problem.domain.types}
    return types.get("".join(_key(w.text) for w in m.words)) or m.obj or str(m.typ)


def _atom_of(pred: str, col: int, mentions: list[_Mention], problem: Problem) -> Atom:
    """The atom of ``pred`` over the objects mentioned, in order of its parameters."""
    args: list[str] = []
    used: set[int] = set()
    for param in problem.domain.predicates[pred]:
        fits = [m for m in mentions if m.index not in used and _fits(m, param.type, args,
                                                                      problem)]
        if fits:
            used.add(fits[0].index)
        args.append(_choose(fits[0] if fits else None, param, args, problem, pred, col))
    for m in mentions:
        if m.index not in used:
            raise TaskError(f"'{m.text}' has no place in {pred}({', '.join(args)})",
                            Position(SOURCE, 1, m.words[0].col))
    return Atom(pred, tuple(args))


def _check_condition(words: list[_Word], mentions: list[_Mention], skip: set[int],
                     problem: Problem, readable: bool) -> None:
    placed = skip | {w.col for m in mentions for w in m.words}
    for w in words:
        if w.col in placed or w.text in FILLER or w.text in NEGATION or w.text in FRAMING:
            continue
        if not readable:
            raise _unreadable(words, problem, frozenset(placed))
        hint = _close(w.text, [*problem.objects, *problem.domain.predicates])
        raise TaskError(f"cannot place '{w.text}' in a what-if condition{hint}; objects: "
                        f"{choices(problem.objects)}", Position(SOURCE, 1, w.col))


def _unreadable(words: list[_Word], problem: Problem, placed: frozenset[int] = frozenset()
                ) -> TaskError:
    """The condition names no predicate: point at its first word that names nothing."""
    preds = list(problem.domain.predicates)
    unknown = next((w for w in words if w.col not in placed
                    and w.text not in FILLER | NEGATION | FRAMING), words[0])
    return TaskError(f"cannot read the what-if condition at '{unknown.text}'"
                     f"{_close(unknown.text, preds)}: name a predicate and its objects "
                     "('the gripper were open'), an atom ('gripper-open(robot)'), or what "
                     f"is not there ('there were no small gear'); predicates: "
                     f"{choices(preds)}", Position(SOURCE, 1, unknown.col))


def answer(q: Question, a: Assessment) -> str:
    """Sentences that answer the question from an assessment."""
    lo, hi = a.success_interval
    task = str(q.task)
    success = (f"I expect to complete {task} with probability {a.success_probability:.2f} "
               f"(95% between {lo:.2f} and {hi:.2f}, from {a.runs} simulated runs).")
    if a.posterior is not None:
        plo, phi = a.posterior.success_interval
        given = f" given {a.posterior.basis}" if a.posterior.basis else ""
        success += (f" How sure my experience makes me of that: 95% between {plo:.2f} and "
                    f"{phi:.2f}{given}.")
    d, ds = a.duration, a.duration_success
    # Each answer names the task it understood: "It" follows the success sentence, which does.
    duration = ""
    if d is not None:
        duration = (f"{task if q.kind == 'duration' else 'It'} should take {d.mean:.0f} s "
                    f"on average (± {d.std:.0f} s; 90% of runs between {d.quantiles[5]:.0f} "
                    f"and {d.quantiles[95]:.0f} s)")
        duration += f", {ds.mean:.0f} s when it succeeds." if ds else "."
    elif q.kind == "duration":
        duration = f"No simulated run of {task} has a duration."
    mlf = a.most_likely_failure
    if mlf is None:
        failure = f"None of the simulated runs of {task} failed."
    else:
        who = f"In {task}, I" if q.kind == "failures" else "I"
        failure = (f"{who} am most likely to fail at {mlf.step} (probability "
                   f"{mlf.probability:.2f}, at {mlf.path}): {mlf.reason}.")
    parts = {"success": [success], "duration": [duration], "failures": [failure]}
    if q.kind == "failures" and len(a.failure_locations) > 1:
        top = ", ".join(f"{loc.step} ({loc.probability:.2f})" for loc in
                        a.failure_locations[:3])
        parts["failures"].append(f"The steps most likely to fail are {top}.")
    text = " ".join(parts[q.kind]) if q.kind in parts else " ".join([success, duration,
                                                                      failure])
    if a.what_if:
        text = f"What if: {'; '.join(a.what_if)}. {text}"
    if a.standin:
        text += " (These figures come from stand-in experience, not from real executions.)"
    return text
