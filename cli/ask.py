"""Questions in the paper's words, answered in sentences.

"What are your expected performance measures for task fetch a large gear?" and the
introduction's three questions: how likely the robot is to complete a task, which actions
are most likely to fail, and how long it will take. The task is written either as a call,
``fetch(robot, largegear, caddy)``, or in words naming a script or action and its objects;
parameters nobody named are filled with the one object of their type.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from selfassess.assess.report import Assessment
from selfassess.domains.errors import Position, TaskError, choices
from selfassess.domains.model import Problem
from selfassess.domains.tasks import Task, ground_call, objects_of, parse_task

_CALL = re.compile(r"[A-Za-z][\w-]*\s*\([^()]*\)")
_STOP = {"a", "an", "the", "task", "to", "for", "me", "please", "of", "your", "you", "my",
         "and", "it", "is", "will", "would", "in", "from", "into"}


@dataclass(frozen=True)
class Question:
    """What was asked: which measures, about which task."""

    kind: str  # "all", "success", "failures" or "duration"
    task: Task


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
    """Find the task a question is about."""
    kind = question_kind(text)
    m = _CALL.search(text)
    if m:
        return Question(kind, parse_task(m.group(0), problem, source="<question>"))
    return Question(kind, _task_in_words(text, problem))


def _task_in_words(text: str, problem: Problem) -> Task:
    domain = problem.domain
    words = re.findall(r"[a-z0-9][\w-]*", text.lower())
    names = [*domain.scripts, *domain.actions]
    verb_at = next(((i, w) for i, w in enumerate(words) if w in names), None)
    if verb_at is None:
        raise TaskError(f"no task named in the question; name one of: {choices(names)} "
                        "(e.g. 'fetch a large gear' or fetch(robot, largegear, caddy))",
                        Position("<question>", 1, 1))
    i, verb = verb_at
    rest = [w for w in words[i + 1:] if w not in _STOP]
    mentioned = _objects_in(rest, problem)
    target = domain.scripts.get(verb) or domain.actions[verb]
    args: list[str] = []
    for param in target.params:
        fits = [o for o in mentioned if domain.is_subtype(problem.objects[o], param.type)
                and o not in args]
        pool = fits or [o for o in objects_of(problem, param.type) if o not in args]
        if len(pool) == 1 or fits:
            args.append(pool[0])
            continue
        raise TaskError(f"which {param.type} for {param.name} of '{verb}'? name one of: "
                        f"{choices(pool)}", Position("<question>", 1, 1))
    return ground_call(verb, args, problem, Position("<question>", 1, 1))


def _objects_in(words: list[str], problem: Problem) -> list[str]:
    """Objects named by runs of words: 'large gear' is largegear, 'screw' the first screw."""
    found: list[str] = []
    i = 0
    while i < len(words):
        for n in (3, 2, 1):
            joined = "".join(words[i:i + n])
            hits = sorted(o for o in problem.objects
                          if o == joined or re.sub(r"\d+$", "", o) == joined)
            if hits:
                found.extend(h for h in hits[:1] if h not in found)
                i += n
                break
        else:
            i += 1
    return found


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
    duration = ""
    if d is not None:
        duration = (f"It should take {d.mean:.0f} s on average (± {d.std:.0f} s; 90% of runs "
                    f"between {d.quantiles[5]:.0f} and {d.quantiles[95]:.0f} s)")
        duration += f", {ds.mean:.0f} s when it succeeds." if ds else "."
    mlf = a.most_likely_failure
    if mlf is None:
        failure = "None of the simulated runs failed."
    else:
        failure = (f"I am most likely to fail at {mlf.step} (probability "
                   f"{mlf.probability:.2f}, at {mlf.path}): {mlf.reason}.")
    parts = {"success": [success], "duration": [duration], "failures": [failure]}
    if q.kind == "failures" and len(a.failure_locations) > 1:
        top = ", ".join(f"{loc.step} ({loc.probability:.2f})" for loc in
                        a.failure_locations[:3])
        parts["failures"].append(f"The steps most likely to fail are {top}.")
    text = " ".join(parts[q.kind]) if q.kind in parts else " ".join([success, duration,
                                                                      failure])
    if a.standin:
        text += " (These figures come from stand-in experience, not from real executions.)"
    return text
