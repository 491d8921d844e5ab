"""The reference interpreter: Algorithm 1 (strict) and section III-D (monitor)."""

from __future__ import annotations

from dataclasses import dataclass

from selfassess.assess.engines.interpreter import Interpreter, Outcome, location
from selfassess.domains.model import (
    Action,
    Atom,
    Domain,
    Problem,
    apply,
    binding_of,
    ground_conj,
)


@dataclass
class Scripted:
    """A world that fails exactly the groups it is told to, in order of execution."""

    failures: dict[int, dict[str, str | None]]  # execution index -> group -> mode
    count: int = 0

    def execute(self, action: Action, args: tuple[str, ...], state: frozenset[Atom],
                path: str) -> Outcome:
        fail = self.failures.get(self.count, {})
        self.count += 1
        b = binding_of(action.params, args)
        ok, modes = [], []
        for g in action.groups:
            if g.name in fail:
                mode = fail[g.name]
                if mode is not None:
                    fm = next(f for f in action.failures if f.name == mode)
                    state = apply(state, ground_conj(fm.literals, b))
                ok.append(False)
                modes.append(mode)
            else:
                state = apply(state, ground_conj(g.literals, b))
                ok.append(True)
                modes.append(None)
        return Outcome(state, 1.0, tuple(ok), tuple(modes))


def run(domain: Domain, problem: Problem, script: str, args: tuple[str, ...], mode: str,
        failures: dict[int, dict[str, str | None]]):  # type: ignore[no-untyped-def]
    interp = Interpreter(domain, Scripted(failures), mode=mode)  # type: ignore[arg-type]
    return interp.run(domain.scripts[script], args, problem.init)


ARGS = ("bot", "caddy", "assembly")


def test_all_succeed(shuttle: Domain, shuttle_problem: Problem) -> None:
    for mode in ("strict", "monitor"):
        r = run(shuttle, shuttle_problem, "shuttle", ARGS, mode, {})
        assert r.success and r.duration == 3.0
        assert Atom("on", ("caddy", "assembly")) in r.state


def test_slip_strict_fails_at_once(shuttle: Domain, shuttle_problem: Problem) -> None:
    r = run(shuttle, shuttle_problem, "shuttle", ARGS, "strict", {0: {"grip": "slipped"}})
    assert not r.success
    assert location(r.stop) == "shuttle(bot, caddy, assembly) / 1:pick-up(bot, caddy)"
    assert r.duration == 1.0  # the failing step counts, nothing after it ran


def test_slip_monitor_goes_on_and_finds_the_root_cause(shuttle: Domain,
                                                       shuttle_problem: Problem) -> None:
    # Section III-D: the caddy slipped, move-to still runs, put-down cannot start.
    r = run(shuttle, shuttle_problem, "shuttle", ARGS, "monitor", {0: {"grip": "slipped"}})
    assert not r.success
    assert location(r.stop) == "shuttle(bot, caddy, assembly) / 3:put-down(bot, caddy, assembly)"
    assert location(r.root) == "shuttle(bot, caddy, assembly) / 1:pick-up(bot, caddy)"
    assert r.reason == "pre-condition not met: holding(bot, caddy)"
    assert Atom("at", ("bot", "assembly")) in r.state
    assert Atom("holding", ("bot", "caddy")) not in r.state
    assert r.duration == 2.0


def test_arm_not_up_is_harmless_under_monitor(shuttle: Domain, shuttle_problem: Problem) -> None:
    # "if up(arm) does not hold, script execution can continue ... and might complete".
    strict = run(shuttle, shuttle_problem, "shuttle", ARGS, "strict", {0: {"arm": None}})
    monitor = run(shuttle, shuttle_problem, "shuttle", ARGS, "monitor", {0: {"arm": None}})
    assert not strict.success
    assert monitor.success


def test_goto_loop_retries_until_held(shuttle: Domain, shuttle_problem: Problem) -> None:
    fails = {0: {"grip": "slipped"}, 1: {"grip": "slipped"}}
    r = run(shuttle, shuttle_problem, "shuttle-retry", ARGS, "monitor", fails)
    assert r.success and r.duration == 5.0
    # The same body entry again in one activation: told apart by its attempt.
    labels = [c.label for c in r.trace.children]
    assert labels == ["1:pick-up(bot, caddy)", "1:pick-up(bot, caddy)#2",
                      "1:pick-up(bot, caddy)#3", "3:move-to(bot, assembly)",
                      "4:put-down(bot, caddy, assembly)"]
    assert [c.status for c in r.trace.children] == ["failure", "failure"] + ["success"] * 3


def test_step_bound_ends_an_endless_loop(shuttle: Domain, shuttle_problem: Problem) -> None:
    fails = {i: {"grip": "slipped"} for i in range(100)}
    r = run(shuttle, shuttle_problem, "shuttle-retry", ARGS, "monitor", fails)
    assert not r.success and r.reason == "step bound (8) reached"
    # It stops at the looping script; the root cause is the pick-up whose failure (the
    # caddy not held) no attempt healed: the first, blamed for it.
    assert location(r.stop) == "shuttle-retry(bot, caddy, assembly)"
    assert location(r.root) == "shuttle-retry(bot, caddy, assembly) / 1:pick-up(bot, caddy)"
    assert [c.label for c in r.trace.children][-1] == "1:pick-up(bot, caddy)#4"
    assert r.duration == 4.0  # four attempts ran, eight entries with the tests


def test_depth_bound_ends_recursion(shuttle: Domain, shuttle_problem: Problem) -> None:
    fails = {i: {"grip": "slipped"} for i in range(100)}
    r = run(shuttle, shuttle_problem, "retry-pick", ("bot", "caddy"), "monitor", fails)
    assert not r.success and r.reason == "depth bound (3) reached"
    assert len(r.stop or ()) == 4  # three nested calls of retry-pick below the root


def test_recursion_that_succeeds(shuttle: Domain, shuttle_problem: Problem) -> None:
    r = run(shuttle, shuttle_problem, "retry-pick", ("bot", "caddy"), "monitor",
            {0: {"grip": "slipped"}})
    assert r.success


def test_same_call_twice_is_two_locations(shuttle: Domain, shuttle_problem: Problem) -> None:
    first = run(shuttle, shuttle_problem, "look-twice", ("bot", "caddy"), "strict",
                {0: {"success": None}})
    second = run(shuttle, shuttle_problem, "look-twice", ("bot", "caddy"), "strict",
                 {1: {"success": None}})
    assert location(first.stop) == "look-twice(bot, caddy) / 1:look(bot, caddy)"
    assert location(second.stop) == "look-twice(bot, caddy) / 2:look(bot, caddy)"


def test_precondition_not_met_fails_before_running(shuttle: Domain,
                                                   shuttle_problem: Problem) -> None:
    state = shuttle_problem.init - {Atom("hand-empty", ("bot",))}
    interp = Interpreter(shuttle, Scripted({}), mode="strict")
    r = interp.run(shuttle.scripts["shuttle"], ARGS, state)
    assert not r.success and r.duration == 0.0
    assert r.reason == "pre-condition not met: hand-empty(bot)"
    assert location(r.stop) == "shuttle(bot, caddy, assembly)"


def test_strict_applies_the_script_effect(fetchit: Domain, fetchit_problem: Problem) -> None:
    interp = Interpreter(fetchit, Scripted({}), mode="strict")
    r = interp.run(fetchit.scripts["assemble"], ("robot", "caddy"), fetchit_problem.init)
    assert r.success
    assert Atom("on", ("caddy", "inspection")) in r.state
    assert len(r.trace.children) == 7


def test_monitor_stops_the_whole_run_where_a_step_cannot_start(
        fetchit: Domain, fetchit_problem: Problem) -> None:
    # The first screw is dropped on the way (carry is the 6th primitive): place cannot start,
    # and that ends the whole run there, two levels down, blaming the carry; no later fetch
    # runs or adds time.
    r = Interpreter(fetchit, Scripted({5: {"keep": "dropped"}}), mode="monitor").run(
        fetchit.scripts["assemble"], ("robot", "caddy"), fetchit_problem.init)
    assert not r.success
    fetch = "assemble(robot, caddy) / 1:fetch(robot, screw1, caddy)"
    assert location(r.stop) == f"{fetch} / 7:place(robot, screw1, caddy)"
    assert location(r.root) == f"{fetch} / 6:carry(robot, screw1, caddy)"
    assert r.reason == "pre-condition not met: holding(robot, screw1)"
    assert [c.label for c in r.trace.children] == ["1:fetch(robot, screw1, caddy)"]
    assert r.duration == 6.0


def test_observations_are_recorded(fetchit: Domain, fetchit_problem: Problem) -> None:
    seen = []
    interp = Interpreter(fetchit, Scripted({}), mode="strict", record=seen.append,
                         source="test", episode="e1")
    interp.run(fetchit.scripts["fetch"], ("robot", "largegear", "caddy"), fetchit_problem.init)
    assert [o.action for o in seen] == ["goto", "find", "opengripper", "grasp", "pickup",
                                        "carry", "place"]
    pickup = seen[4]
    assert pickup.path == "fetch(robot, largegear, caddy) / 5:pickup(robot, largegear)"
    assert Atom("holding", ("robot", "largegear")) in pickup.after
    # Only relevant atoms: pickup's conditions do not mention the caddy station.
    assert Atom("at", ("robot", "caddy")) not in pickup.before
    assert all(o.episode == "e1" and o.source == "test" for o in seen)


KIT = ("bot", "part", "box")


def test_a_step_that_cannot_start_deep_down_ends_the_run_there(stow: Domain,
                                                               stow_problem: Problem) -> None:
    """The first grasp knocks the part off (execution 1, after open-box): under monitor the
    retry cannot start, and the run ends there, three scripts down; under strict the first
    grasp's failure ends it."""
    fails = {1: {"success": "knocked-off"}}
    grab = "kit(bot, part, box) / 2:stow-one(bot, part, box) / 1:grab(bot, part)"
    r = run(stow, stow_problem, "kit", KIT, "monitor", fails)
    assert location(r.stop) == location(r.root) == f"{grab} / 1:grasp(bot, part)#2"
    assert r.reason == "pre-condition not met: reachable(part)"
    assert r.duration == 2.0  # open-box and the first grasp; nothing after the stop
    # The trace: no later step of any caller is in it, and every caller failed.
    assert [c.label for c in r.trace.children] == ["1:open-box(bot, box)",
                                                   "2:stow-one(bot, part, box)"]
    stow_one = r.trace.children[1]
    assert [c.label for c in stow_one.children] == ["1:grab(bot, part)"]
    attempts = stow_one.children[0].children
    assert [(c.label, c.status, c.duration) for c in attempts] == [
        ("1:grasp(bot, part)", "failure", 1.0), ("1:grasp(bot, part)#2", "failure", 0.0)]
    assert attempts[1].outcome is None and attempts[1].reason == r.reason
    assert (r.trace.status, stow_one.status, stow_one.children[0].status) == \
        ("failure",) * 3
    strict = run(stow, stow_problem, "kit", KIT, "strict", fails)
    assert location(strict.stop) == f"{grab} / 1:grasp(bot, part)"
    assert strict.duration == 2.0


def test_a_box_not_opened_stops_the_stow_not_the_kit_end(stow: Domain,
                                                         stow_problem: Problem) -> None:
    # Under monitor the failed open-box does not stop the run; the stow cannot start, and
    # that ends it, blamed on the open-box; the tidy never runs.
    r = run(stow, stow_problem, "kit", KIT, "monitor", {0: {"success": None}})
    assert location(r.stop) == \
        "kit(bot, part, box) / 2:stow-one(bot, part, box) / 2:stow(bot, part, box)"
    assert location(r.root) == "kit(bot, part, box) / 1:open-box(bot, box)"
    assert r.duration == 2.0
    assert "3:tidy(bot)" not in [c.label for c in r.trace.children]
