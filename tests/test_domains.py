"""Reading domains: PDDL through unified-planning, DNF by its walker, the companion file."""

from __future__ import annotations

from selfassess.domains.model import Atom, Call, Domain, Goto, Literal

TABLE_I = {"find", "grasp", "pickup", "release", "goto", "place", "deliver", "carry",
           "opengripper", "closegripper"}


def test_fetchit_has_every_table_i_action(fetchit: Domain) -> None:
    # ... and the alternatives planners choose between: a second grasp, the long routes.
    # ... and taking the caddy along on the base instead of a trip per part.
    assert set(fetchit.actions) == TABLE_I | {"grasp-top", "goto-perimeter", "carry-perimeter",
                                              "load-caddy", "place-onboard", "deliver-onboard"}


def test_table_i_post_conditions(fetchit: Domain) -> None:
    def effects(name: str) -> set[str]:
        return {str(lit) for lit in fetchit.actions[name].effects}

    assert "see(?a, ?p)" in effects("find")
    assert "grasping(?a, ?p)" in effects("grasp")
    assert "holding(?a, ?p)" in effects("pickup")
    assert {"¬grasping(?a, ?p)", "¬holding(?a, ?p)"} <= effects("release")
    assert {"at(?a, ?to)", "¬at(?a, ?from)"} <= effects("goto")
    assert "in(?p, ?c)" in effects("place")
    assert "on(?c, inspection)" in effects("deliver")


def test_disjunctive_preconditions_become_alternatives(fetchit: Domain) -> None:
    pickup = fetchit.actions["pickup"]
    assert len(pickup.pre) == 3  # held in a side grasp, in a top grasp, or not yet grasped
    assert pickup.pre[0] == (Literal(Atom("grasping", ("?a", "?p"))),
                             Literal(Atom("grasp-from-top", ("?a", "?p")), False))
    assert len(fetchit.actions["release"].pre) == 2


def test_negative_precondition(fetchit: Domain) -> None:
    find = fetchit.actions["find"]
    assert Literal(Atom("holding", ("?a", "?p")), positive=False) in find.pre[0]


def test_imply_is_normalised_by_the_dnf_walker(shuttle: Domain) -> None:
    # (imply (holding ?r ?x) (arm-up ?r)) is ¬holding ∨ arm-up: two disjuncts.
    look = shuttle.actions["look"]
    assert set(look.pre) == {(Literal(Atom("holding", ("?r", "?x")), False),),
                             (Literal(Atom("arm-up", ("?r",))),)}


def test_table_ii_scripts(fetchit: Domain) -> None:
    fetch = fetchit.scripts["fetch"]
    assert [s.name for s in fetch.body if isinstance(s, Call)] == [
        "goto", "find", "opengripper", "grasp", "pickup", "carry", "place"]
    assemble = fetchit.scripts["assemble"]
    calls = [s for s in assemble.body if isinstance(s, Call)]
    assert [c.name for c in calls] == ["fetch"] * 6 + ["deliver"]
    assert [c.args[1] for c in calls[:6]] == ["screw1", "screw2", "smallgear", "largegear",
                                              "gearboxtop", "gearboxbottom"]


def test_groups_partition_the_effects(fetchit: Domain) -> None:
    carry = fetchit.actions["carry"]
    assert [g.name for g in carry.groups] == ["arrive", "keep"]
    assert {f.name: f.group for f in carry.failures} == {
        "stuck": "arrive", "off-station": "arrive", "dropped": "keep", "lost-grip": "keep"}


def test_gotos_and_bounds(shuttle: Domain, fetchit: Domain) -> None:
    retry = shuttle.scripts["shuttle-retry"]
    assert isinstance(retry.body[1], Goto) and retry.body[1].target == 1
    assert retry.max_steps == 8
    assert shuttle.scripts["retry-pick"].max_depth == 3
    assert any(isinstance(s, Goto) for s in fetchit.scripts["fetch-retry"].body)


def test_problem_objects_and_goal(fetchit_problem) -> None:  # type: ignore[no-untyped-def]
    assert fetchit_problem.objects["robot"] == "agent"
    assert fetchit_problem.objects["largegear"] == "gear"
    assert Atom("at", ("robot", "caddy")) in fetchit_problem.init
    assert len(fetchit_problem.goal) == 1 and len(fetchit_problem.goal[0]) == 7


def test_every_fetchit_problem_loads(fetchit: Domain) -> None:
    import glob
    import os

    from selfassess.domains import load_problem

    paths = glob.glob(os.path.join(os.path.dirname(fetchit.domain_path), "problems", "*.pddl"))
    assert len(paths) == 9
    for p in paths:
        assert load_problem(fetchit, p).goal


def test_place_and_deliver_are_learned_by_what_the_caddy_holds(fetchit: Domain) -> None:
    """place's pre-condition tells an empty caddy from an occupied one, and deliver's a full
    caddy from any other, so that each case is learned from its own observations."""
    from selfassess.domains.ground import pre_set
    from selfassess.domains.model import binding_of, ground_conj

    def atoms(*text: str) -> frozenset[Atom]:
        out = set()
        for t in text:
            pred, rest = t.split("(")
            out.add(Atom(pred, tuple(a.strip() for a in rest.rstrip(")").split(","))))
        return frozenset(out)

    place, deliver = fetchit.actions["place"], fetchit.actions["deliver"]
    held = ("holding(robot, smallgear)", "at(robot, caddy)")
    args = ("robot", "smallgear", "caddy")
    empty = pre_set(place, args, atoms(*held))
    occupied = pre_set(place, args, atoms(*held, "in(screw1, caddy)"))
    top = pre_set(place, args, atoms(*held, "grasp-from-top(robot, smallgear)"))
    assert empty > occupied and len(occupied) == 1 and len(empty) == 2
    assert top.isdisjoint(empty) and len(top) == 2
    parts = ("screw1", "screw2", "smallgear", "largegear", "gearboxtop", "gearboxbottom")
    ready = ("at(robot, caddy)", "hand-empty(robot)")
    full = pre_set(deliver, ("robot", "caddy"), atoms(*ready, *(f"in({p}, caddy)" for p in parts)))
    some = pre_set(deliver, ("robot", "caddy"), atoms(*ready, "in(screw1, caddy)"))
    assert full > some and len(some) == 1 and len(full) == 2
    assert {f.name for f in deliver.failures} == {"caddy-grasp", "off-station",
                                                  "caddy-off-table", "spilled"}
    # The onboard actions are split the same way: place-onboard on the caddy empty,
    # deliver-onboard on the caddy full; deliver-onboard fails on a spill as deliver does.
    onboard = fetchit.actions["place-onboard"]
    held = ("holding(robot, smallgear)", "at(robot, smallgear)", "caddy-loaded(robot, caddy)")
    empty = pre_set(onboard, args, atoms(*held))
    occupied = pre_set(onboard, args, atoms(*held, "in(screw1, caddy)"))
    assert empty > occupied and len(occupied) == 1 and len(empty) == 2
    dob = fetchit.actions["deliver-onboard"]
    ready = ("caddy-loaded(robot, caddy)", "at(robot, largegear)", "hand-empty(robot)")
    d_args = ("robot", "caddy", "largegear")
    full = pre_set(dob, d_args, atoms(*ready, *(f"in({p}, caddy)" for p in parts)))
    some = pre_set(dob, d_args, atoms(*ready, "in(screw1, caddy)"))
    assert full > some and len(some) == 1 and len(full) == 2
    assert [f.name for f in dob.failures] == ["off-station", "caddy-grasp", "caddy-off-table",
                                              "spilled"]
    assert Atom("spilled", ("caddy",)) in {lit.atom for g in dob.groups for lit in
                                           ground_conj(g.literals, binding_of(dob.params,
                                                                              d_args))}


def test_a_place_that_knocks_a_part_out_is_that_places_failure(fetchit: Domain) -> None:
    """place has two success groups: the part put into the caddy, and the parts already in it
    kept there; a part knocked out fails the second with `knocked-out`, whatever became of the
    part placed. So deliver, which starts from the caddy as it is, is not charged with it."""
    from selfassess.domains.model import binding_of, ground_conj

    for name in ("place", "place-onboard"):
        place = fetchit.actions[name]
        assert [g.name for g in place.groups] == ["put", "keep"], name
        assert [f.name for f in place.failures_of("keep")] == ["knocked-out"], name
        args = ("robot", "smallgear", "caddy")
        b = binding_of(place.params, args)
        after = frozenset({Atom("in", ("smallgear", "caddy")), Atom("hand-empty", ("robot",)),
                           Atom("gripper-open", ("robot",)), Atom("spilled", ("caddy",))})
        put, keep = (all(lit.holds(after) for lit in ground_conj(g.literals, b))
                     for g in place.groups)
        assert put and not keep, name
        (mode,) = place.failures_of("keep")
        assert all(lit.holds(after) for lit in ground_conj(mode.literals, b)), name
