"""The rest of a task from a place in its program is the task, conditioned: by the law of
total probability over the first primitive's outcomes, the exact evaluation of the task
equals the outcomes' probabilities times the exact evaluations of its continuation from
each outcome's state (success, expected duration, and every failure location written back
in the task's labels)."""

from __future__ import annotations

from collections import defaultdict

import pytest

from selfassess.assess.engines.continuation import Frame, continuation, original_path
from selfassess.assess.engines.exact import ExactEvaluator
from selfassess.assess.engines.interpreter import Mode, call_label, location
from selfassess.assess.experience.loading import Experience
from selfassess.assess.model.learned import LearnedModel
from selfassess.domains.model import Action, Atom, Call, Domain, Problem, Script, apply

from conftest import shuttle_experience

TOL = 1e-9


def _branches(model: LearnedModel, action: Action, args: tuple[str, ...],
              state: frozenset[Atom]) -> list[tuple[float, bool, float, frozenset[Atom]]]:
    """(probability, success, mean duration, state after) of each outcome."""
    m = model.model(action, args, state)
    out = []
    for br in m.branches:
        s = state
        for lits in br.updates:
            s = apply(s, lits)
        out.append((br.prob, all(br.groups_ok), m.durations[br.label].mean, s))
    return out


def _frames_to_first(domain: Domain, script: Script, args: tuple[str, ...]
                     ) -> tuple[list[Frame], Action, tuple[str, ...], tuple[str, ...]]:
    """The frames down to ``script``'s first primitive, that primitive, its ground
    arguments and its location."""
    frames: list[Frame] = []
    path = [f"{script.name}({', '.join(args)})"]
    while True:
        step = script.body[0]
        assert isinstance(step, Call)
        binding = dict(zip((p.name for p in script.params), args, strict=True))
        inner = tuple(binding.get(a, a) for a in step.args)
        frames.append(Frame(script, args, 0, 1))
        path.append(f"1:{step.name}({', '.join(inner)})")
        if step.name in domain.actions:
            return frames, domain.actions[step.name], inner, tuple(path)
        script, args = domain.scripts[step.name], inner


def _check(model: LearnedModel, problem: Problem, name: str, args: tuple[str, ...],
           mode: Mode) -> None:
    domain = model.domain
    script = domain.scripts[name]
    whole = ExactEvaluator(model, mode).evaluate(script, args, problem.init)
    frames, action, act_args, first = _frames_to_first(domain, script, args)
    cont = continuation(domain, tuple(frames))
    rest_of = ExactEvaluator(model.for_domain(cont.domain), mode)  # one memo for all
    p_ok = mean = 0.0
    stops: dict[str, float] = defaultdict(float)
    for p, ok, d, state in _branches(model, action, act_args, problem.init):
        mean += p * d
        if not ok and mode == "strict":
            stops[location(first)] += p
            continue
        rest = rest_of.evaluate(cont.script, cont.args, state)
        p_ok += p * rest.success_probability
        mean += p * rest.expected_duration
        for where, q in rest.failure_locations.items():
            back = original_path(cont, tuple(where.split(" / ")))
            stops[location(back)] += p * q
    assert p_ok == pytest.approx(whole.success_probability, abs=TOL)
    assert mean == pytest.approx(whole.expected_duration, rel=TOL)
    assert set(stops) == set(whole.failure_locations)
    for where, q in whole.failure_locations.items():
        assert stops[where] == pytest.approx(q, abs=TOL), where


# assemble under monitor semantics takes the exact evaluator about a minute: left out.
@pytest.mark.parametrize("task,mode", [(("fetch", ("robot", "largegear", "caddy")), "strict"),
                                       (("fetch", ("robot", "largegear", "caddy")), "monitor"),
                                       (("assemble", ("robot", "caddy")), "strict")])
def test_fetchit_rest_of_the_task(fetchit_problem: Problem, standin_experience: Experience,
                                  task: tuple[str, tuple[str, ...]], mode: Mode) -> None:
    model = LearnedModel(fetchit_problem.domain, standin_experience.observations,
                         fetchit_problem.objects)
    _check(model, fetchit_problem, task[0], task[1], mode)


@pytest.mark.parametrize("mode", ["strict", "monitor"])
def test_a_retry_loop_keeps_its_step_budget(shuttle: Domain, shuttle_problem: Problem,
                                            mode: Mode) -> None:
    # shuttle-retry jumps back to its pick-up while the caddy is not held, at most 8 body
    # entries a run: the continuation must jump to the entry after the pick-up, reach the
    # loop's target in the shifted body, and have 7 entries left.
    exp = shuttle_experience(shuttle, shuttle_problem)
    model = LearnedModel(shuttle, exp.observations, shuttle_problem.objects)
    _check(model, shuttle_problem, "shuttle-retry", ("bot", "caddy", "assembly"), mode)


def test_a_frame_must_be_inside_its_body(shuttle: Domain) -> None:
    script = shuttle.scripts["shuttle"]
    with pytest.raises(ValueError, match="frame of 'shuttle' at entry 4 of 3"):
        continuation(shuttle, (Frame(script, ("bot", "caddy", "assembly"), 3, 4),))


def test_attempts_go_on_counting(shuttle: Domain) -> None:
    # The second pick-up of shuttle-retry just ran (pick-up, the GOTO, pick-up again): the
    # next one the continuation runs is the third attempt, and 5 of its 8 entries are left.
    script = shuttle.scripts["shuttle-retry"]
    args = ("bot", "caddy", "assembly")
    cont = continuation(shuttle, (Frame(script, args, 0, 3, ((0, 2),)),))
    assert cont.script.max_steps == 5 + 1  # and the jump to the entry after the pick-up
    again = (call_label(cont.script.name, args), "2:pick-up(bot, caddy)")
    assert original_path(cont, again) == ("shuttle-retry(bot, caddy, assembly)",
                                          "1:pick-up(bot, caddy)#3")
    later = (again[0], "4:move-to(bot, assembly)")
    assert original_path(cont, later)[1] == "3:move-to(bot, assembly)"
