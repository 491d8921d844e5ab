"""Executing the domain's actions in the Drake arena: every executor's effect checked against
the plant's poses, a seeded end-to-end fetch recorded into a real database, a forced failure
observed as one, the registry checked both ways, the command line."""

from __future__ import annotations

import math
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from conftest import document, need

need("drake", "pydrake")

from click.testing import CliRunner

from selfassess.assess.engines.interpreter import Interpreter
from selfassess.assess.experience.sqlite import ExperienceStore
from selfassess.cli.main import cli
from selfassess.domains.errors import DomainError
from selfassess.domains.model import Atom, Domain, Problem
from selfassess.domains.tasks import parse_task
from selfassess.drake_arena.executors import REGISTRY, TABLE_I, check_registry
from selfassess.drake_arena.motion import P_GQ
from selfassess.drake_arena.world import Arenas

pytestmark = pytest.mark.drake

FETCH = "fetch(robot, largegear, caddy)"


@pytest.fixture(scope="module")
def arenas(fetchit: Domain) -> Arenas:
    return Arenas(fetchit)


def _episode(arenas: Arenas, problem: Problem, task: str, seed: int):  # type: ignore[no-untyped-def]
    t = parse_task(task, problem)
    return arenas.episode(t.target, t.call.args, problem.init, np.random.default_rng([seed, 0]))


def test_registry_matches_the_domain_both_ways(fetchit: Domain, shuttle: Domain,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    check_registry(fetchit)
    # Every action of the domain runs in the arena, the onboard ones too.
    assert set(TABLE_I) <= set(REGISTRY) == set(fetchit.actions)
    # A domain without the executors' actions: every executor must name one of its actions.
    with pytest.raises(DomainError, match=r"the arena's executors .* name no action of domain "
                       r"'shuttle'"):
        check_registry(shuttle, required=())
    monkeypatch.delitem(REGISTRY, "place")
    with pytest.raises(DomainError, match=r"the arena has no executor for place; executors: "
                       r"carry, carry-perimeter, closegripper, deliver"):
        check_registry(fetchit)


def test_a_task_using_an_action_without_an_executor_is_refused(
        fetchit: Domain, fetchit_problem: Problem, monkeypatch: pytest.MonkeyPatch) -> None:
    t = parse_task("assemble-onboard(robot, caddy)", fetchit_problem)
    assert Arenas.check(fetchit, t.target, t.call.args) >= {"caddy", "screw1", "gearboxbottom"}
    # Without its executors (a domain the arena only partly executes), the task is refused
    # before anything runs, naming what is missing.
    for name in ("load-caddy", "deliver-onboard"):
        monkeypatch.delitem(REGISTRY, name)
    with pytest.raises(DomainError, match=r"the arena cannot execute deliver-onboard, "
                       r"load-caddy \(in assemble-onboard\)"):
        Arenas.check(fetchit, t.target, t.call.args)


def test_each_executor_does_what_the_plant_shows(arenas: Arenas,
                                                 fetchit_problem: Problem) -> None:
    ep = _episode(arenas, fetchit_problem, FETCH, 5)
    arena = ep.world.arena
    st, sc = arena.station, arena.scenario

    def run(name: str, *args: str) -> frozenset[Atom]:
        REGISTRY[name](arena, ("robot", *args))
        return arena.observer.atoms()

    atoms = run("goto", "largegear", "caddy")
    goal = sc.station("largegear")
    q = st.robot_positions()
    # The base stops near the station, off by the localisation error (σ 1.5 cm), not at it.
    assert 0 < math.hypot(q[0] - goal.x, q[1] - goal.y) < 0.05
    assert Atom("at", ("robot", "largegear")) in atoms
    atoms = run("find", "largegear")
    seen = arena.beliefs.seen["largegear"]
    true = arena.observer.as_believed(st.pose("largegear").translation())
    assert 0 < np.linalg.norm(seen - true) < 0.04  # perceived with noise (σ 1 cm)
    assert Atom("see", ("robot", "largegear")) in atoms
    atoms = run("opengripper")
    assert min(st.robot_positions()[-2:]) > 0.045 and Atom("gripper-open", ("robot",)) in atoms
    atoms = run("grasp", "largegear")
    assert st.touching("left_finger", "largegear") and st.touching("right_finger", "largegear")
    assert st.touching("largegear", "largegear_table") == "hydroelastic"  # still on its table
    assert Atom("grasping", ("robot", "largegear")) in atoms
    assert Atom("holding", ("robot", "largegear")) not in atoms
    atoms = run("pickup", "largegear")
    gear = st.pose("largegear").translation()
    assert gear[2] - (sc.table("largegear_table").height + 0.0575) > 0.2  # carried high
    assert st.touching("largegear", "largegear_table") is None
    assert Atom("holding", ("robot", "largegear")) in atoms
    t0 = st.time
    atoms = run("carry", "largegear", "caddy")
    assert st.time - t0 > math.hypot(goal.x - sc.station("caddy").x,
                                     goal.y - sc.station("caddy").y) / sc.robot.nav_speed
    assert {Atom("at", ("robot", "caddy")), Atom("holding", ("robot", "largegear"))} <= atoms
    atoms = run("place", "largegear", "caddy")
    X_WC = st.pose("caddy")
    p_C = X_WC.inverse().multiply(st.pose("largegear").translation())
    inner = sc.caddy.size[0] / 2 - sc.caddy.wall
    assert abs(p_C[0]) < inner and abs(p_C[1]) < inner and 0 < p_C[2] < sc.caddy.size[2]
    assert st.touching("left_finger", "largegear") is None
    assert {Atom("in", ("largegear", "caddy")), Atom("hand-empty", ("robot",))} <= atoms
    atoms = run("closegripper")
    assert max(st.robot_positions()[-2:]) < 0.005 and Atom("gripper-open", ("robot",)) \
        not in atoms
    atoms = run("deliver", "caddy")
    table = sc.table("inspection_table")
    p = st.pose("caddy").translation()
    assert abs(p[0] - table.x) < table.length / 2 and abs(p[1] - table.y) < table.width / 2
    assert abs(p[2] - table.height) < 0.01  # resting on the inspection table
    assert {Atom("on", ("caddy", "inspection")), Atom("at", ("robot", "inspection")),
            Atom("in", ("largegear", "caddy"))} <= atoms  # the gear rode along in it


def test_the_tray_rides_on_the_base_within_reach_of_the_arm(arenas: Arenas,
                                                            fetchit_problem: Problem) -> None:
    """The tray is part of the base (it moves with it), clear of the base and below every
    tabletop, and the arm reaches every point the onboard executors take the hand to in its
    usual posture (the upper arm not turned over)."""
    from pydrake.all import RollPitchYaw

    from selfassess.drake_arena import acting as ex
    from selfassess.drake_arena import tray as onboard
    from selfassess.drake_arena.models import caddy_layout
    from selfassess.drake_arena.motion import side_grasp_rotation, top_grasp_rotation
    from selfassess.drake_arena.station import ROBOT_JOINTS

    ep = _episode(arenas, fetchit_problem, FETCH, 5)
    arena = ep.world.arena
    st, sc, tray = arena.station, arena.scenario, arena.scenario.robot.tray
    for x, y, yaw in ((-0.4, -0.45, -1.5708), (0.3, 0.2, 0.7)):
        q = st.robot_positions()
        q[:3] = (x, y, yaw)
        st.set_robot_positions(q)
        X_BT = st.pose("base").InvertAndCompose(arena.observer.tray_pose())
        assert np.allclose(X_BT.translation(), (tray.x, tray.y, tray.z))
        assert RollPitchYaw(X_BT.rotation()).vector() == pytest.approx((0, 0, tray.yaw))
    inspector = st.scene_graph.model_inspector()
    base = st.plant.GetBodyByName("base")
    names = {inspector.GetName(g) for g in st.plant.GetCollisionGeometriesForBody(base)}
    assert {"robot::tray_plate", "robot::tray_lip_px"} <= names  # it collides, as the base
    # Beside the base, and the caddy on it (handle and all) below every tabletop.
    assert math.hypot(tray.x, tray.y) - tray.pocket / 2 >= sc.robot.base_radius
    top = tray.z + sc.caddy.size[2] + sc.caddy.handle_height
    assert top < min(t.height for t in sc.tables) - 0.4
    # Reach, from the start (at the caddy station, the arm raised): the tray's pose relative
    # to the base is all that counts.
    q0 = st.commanded()
    st.set_robot_positions(q0)
    origin, cyaw = onboard._tray_caddy_frame(arena)
    byaw = float(q0[2])
    roll = ROBOT_JOINTS.index("upperarm_roll")

    def reach(R: object, *points: np.ndarray) -> None:
        """As the executors move: to the first point from the raised arm, then in straight
        lines on the same branch (straight_path raises when it cannot)."""
        q = arena.skills.ik.solve(q0, points[0], R, angle=0.15)
        assert q is not None, points[0]
        path = onboard.straight_path(arena.skills, q, points[0], R, *points[1:])
        assert max(abs(p[roll]) for p in [q, *path]) < math.pi / 2

    handle = origin + np.array(caddy_layout(sc.caddy).handle)
    pre = handle + np.array([0.0, 0.0, ex.ABOVE])
    reach(top_grasp_rotation(byaw), onboard._column(arena, pre, 1.05),
          onboard._column(arena, pre, float(pre[2])), pre, handle)
    c, s_ = math.cos(cyaw), math.sin(cyaw)
    for part in sc.parts:
        sx, sy, _ = part.slot
        at = origin + np.array([c * sx - s_ * sy, s_ * sx + c * sy, 0.0])
        if part.shape == "box":  # held by its near end
            at -= (max(part.size[:2]) / 2 - ex.END_GRASP) * np.array(
                [math.cos(byaw), math.sin(byaw), 0.0])
        at[2] = origin[2] + sc.caddy.size[2] + sc.caddy.handle_height + onboard.CLEAR + \
            part.size[2] / 2
        release = at.copy()
        release[2] = origin[2] + sc.caddy.size[2] + ex.RELEASE
        reach(side_grasp_rotation(byaw), onboard._column(arena, at, ex.CARRY_BOTTOM + 0.05),
              onboard._column(arena, at, float(at[2])), at, release)


@pytest.mark.parametrize("mode", ["strict", "monitor"])
def test_onboard_actions_do_what_the_plant_shows(arenas: Arenas, fetchit: Domain,
                                                fetchit_problem: Problem, mode: str) -> None:
    """load-caddy; fetch-onboard of the large gear, a script run by the interpreter under
    either semantics; deliver-onboard. On a fixed seed each succeeds, the atoms are what the
    plant's poses show, and so is the script's outcome."""
    # Seed 3 stopped deliver-onboard's base 5.7 cm across the inspection station (a 2.8σ
    # localisation error: off-station, as the arena shows) once the caddy's own start was drawn.
    ep = _episode(arenas, fetchit_problem, FETCH, 5)
    world, arena = ep.world, ep.world.arena
    st, sc = arena.station, arena.scenario
    state = ep.state

    def run(name: str, *args: str) -> frozenset[Atom]:
        nonlocal state
        out = world.execute(fetchit.actions[name], ("robot", *args), state, name)
        assert out.success, (name, out.modes, world.errors)
        state = out.state
        return state

    def on_tray() -> np.ndarray:
        return np.asarray(arena.observer.tray_pose().InvertAndCompose(st.pose("caddy"))
                          .translation())

    def in_caddy(part: str) -> bool:
        p_C = st.pose("caddy").inverse().multiply(st.pose(part).translation())
        inner = sc.caddy.size[0] / 2 - sc.caddy.wall
        return bool(abs(p_C[0]) < inner and abs(p_C[1]) < inner and 0 < p_C[2] < sc.caddy.size[2])

    atoms = run("load-caddy", "caddy")
    p = on_tray()
    pocket = sc.robot.tray.pocket / 2 - sc.caddy.size[0] / 2
    assert abs(p[0]) <= pocket and abs(p[1]) <= pocket and abs(p[2]) < 0.005  # in the pocket
    assert st.touching("caddy", "caddy_table") is None
    assert {Atom("caddy-loaded", ("robot", "caddy")), Atom("at", ("robot", "caddy")),
            Atom("hand-empty", ("robot",))} <= atoms
    # The script: goTo (the caddy rides along), find, openGripper, grasp, pickup, place-onboard.
    fetched = Interpreter(fetchit, world, mode=mode).run(  # type: ignore[arg-type]
        fetchit.scripts["fetch-onboard"], ("robot", "largegear", "caddy", "caddy"), state)
    observed = arena.observer.atoms()
    assert fetched.success and [c.status for c in fetched.trace.children] == ["success"] * 6
    assert fetched.state == observed  # the script's effect, in(largegear, caddy), is observed
    state = observed
    # It rode along: live (not left frozen at the caddy station), on the tray at the station.
    assert "caddy" not in st.frozen and abs(on_tray()[2]) < 0.005
    assert in_caddy("largegear") and st.touching("left_finger", "largegear") is None
    assert {Atom("in", ("largegear", "caddy")), Atom("caddy-loaded", ("robot", "caddy")),
            Atom("hand-empty", ("robot",)), Atom("at", ("robot", "largegear"))} <= observed
    assert Atom("dropped", ("largegear",)) not in observed  # low on the tray, not on the floor
    atoms = run("deliver-onboard", "caddy", "largegear")
    table = sc.table("inspection_table")
    p = st.pose("caddy").translation()
    assert abs(p[0] - table.x) < table.length / 2 and abs(p[1] - table.y) < table.width / 2
    assert abs(p[2] - table.height) < 0.01 and in_caddy("largegear")
    assert {Atom("on", ("caddy", "inspection")), Atom("at", ("robot", "inspection")),
            Atom("in", ("largegear", "caddy"))} <= atoms
    assert Atom("caddy-loaded", ("robot", "caddy")) not in atoms


def test_top_grasp_release_and_the_long_route(arenas: Arenas, fetchit_problem: Problem) -> None:
    ep = _episode(arenas, fetchit_problem, "fetch(robot, screw1, caddy)", 5)
    arena = ep.world.arena
    st = arena.station
    for name, args in (("goto-perimeter", ("screw1", "caddy")), ("find", ("screw1",)),
                       ("opengripper", ()), ("grasp-top", ("screw1",))):
        REGISTRY[name](arena, ("robot", *args))
    atoms = arena.observer.atoms()
    assert {Atom("grasping", ("robot", "screw1")), Atom("grasp-from-top", ("robot", "screw1")),
            Atom("at", ("robot", "screw1"))} <= atoms
    # The gripper points down: its approach axis is the world's -z.
    assert arena.skills.gripper_pose().rotation().col(0)[2] < -0.99
    REGISTRY["release"](arena, ("robot", "screw1"))
    atoms = arena.observer.atoms()
    assert st.touching("screw1", "screw_table") == "hydroelastic"  # let go on the table
    assert {Atom("hand-empty", ("robot",)), Atom("gripper-open", ("robot",))} <= atoms
    assert Atom("grasping", ("robot", "screw1")) not in atoms


def test_a_part_moved_after_find_is_a_missed_grasp(arenas: Arenas, fetchit: Domain,
                                                   fetchit_problem: Problem) -> None:
    from pydrake.all import RigidTransform

    ep = _episode(arenas, fetchit_problem, FETCH, 4)
    world, arena = ep.world, ep.world.arena
    st = arena.station
    state = ep.state
    for name, args in (("goto", ("robot", "largegear", "caddy")), ("find", ("robot", "largegear")),
                       ("opengripper", ("robot",))):
        state = world.execute(fetchit.actions[name], args, state, name).state
    assert Atom("see", ("robot", "largegear")) in state
    # Someone slides the gear 12 cm along its table after the robot looked.
    body = st.plant.GetBodyByName("largegear")
    X = st.pose("largegear")
    st.plant.SetFreeBodyPose(st.plant_context, body,
                             RigidTransform(X.rotation(), X.translation() + np.array([0.12, 0, 0])))
    out = world.execute(fetchit.actions["grasp"], ("robot", "largegear"), state, "grasp")
    assert not out.success and out.modes == ("missed",)
    assert Atom("grasping", ("robot", "largegear")) not in out.state
    assert Atom("see", ("robot", "largegear")) not in out.state  # it is not where it was seen
    assert Atom("hand-empty", ("robot",)) in out.state
    assert Atom("gripper-open", ("robot",)) not in out.state
    # Where the hand closed, against the gear where the robot would see it (the grasp point
    # is planned from the believed base: both in its frame).
    tip = arena.skills.gripper_pose().multiply(P_GQ)
    gear = arena.observer.as_believed(st.pose("largegear").translation())
    assert np.linalg.norm(tip[:2] - gear[:2]) > 0.08


def test_place_and_deliver_perceive_where_the_caddy_is(arenas: Arenas, fetchit: Domain,
                                                      fetchit_problem: Problem) -> None:
    """The caddy is perceived before a place, not taken from the map: moved 5 cm away from
    the robot and turned after the robot left it, it still receives the part in its slot and is
    delivered; a part that then leaves it reads as spilled."""
    from pydrake.all import RigidTransform, RotationMatrix

    ep = _episode(arenas, fetchit_problem, FETCH, 5)
    world, arena = ep.world, ep.world.arena
    st, sc = arena.station, arena.scenario
    state = ep.state
    steps = (("goto", ("robot", "largegear", "caddy")), ("find", ("robot", "largegear")),
             ("opengripper", ("robot",)), ("grasp", ("robot", "largegear")),
             ("pickup", ("robot", "largegear")), ("carry", ("robot", "largegear", "caddy")))
    for name, args in steps:
        out = world.execute(fetchit.actions[name], args, state, name)
        assert out.success, name
        state = out.state
    body = st.plant.GetBodyByName("caddy")
    X = st.pose("caddy")
    moved = RigidTransform(RotationMatrix.MakeZRotation(0.1).multiply(X.rotation()),
                           X.translation() + np.array([0.03, -0.05, 0.0]))
    st.plant.SetFreeBodyPose(st.plant_context, body, moved)
    # The slot the map would give is 5 cm off, beyond the caddy's near wall.
    out = world.execute(fetchit.actions["place"], ("robot", "largegear", "caddy"), state,
                        "place")
    assert out.success and Atom("in", ("largegear", "caddy")) in out.state
    assert np.linalg.norm(st.pose("caddy").translation()[:2] - moved.translation()[:2]) < 0.02
    out = world.execute(fetchit.actions["deliver"], ("robot", "caddy"), out.state, "deliver")
    assert out.success and Atom("on", ("caddy", "inspection")) in out.state
    assert Atom("spilled", ("caddy",)) not in out.state
    # The gear taken out of the caddy and put on the inspection table beside it: spilled.
    gear = st.plant.GetBodyByName("largegear")
    t = sc.table("inspection_table")
    st.plant.SetFreeBodyPose(st.plant_context, gear, RigidTransform(
        [t.x + 0.3, t.y, t.height + 0.06]))
    atoms = arena.observer.atoms()
    assert Atom("spilled", ("caddy",)) in atoms and Atom("in", ("largegear", "caddy")) \
        not in atoms


def test_a_seeded_fetch_is_recorded_and_reproducible(arenas: Arenas, fetchit: Domain,
                                                     fetchit_problem: Problem,
                                                     tmp_path: Path) -> None:
    db = str(tmp_path / "arena.db")
    runs = []
    for _ in range(2):
        ep = _episode(arenas, fetchit_problem, FETCH, 7)
        with ExperienceStore(db) as store:
            interp = Interpreter(fetchit, ep.world, record=store.add, source="drake",
                                 episode="e7")
            t = parse_task(FETCH, fetchit_problem)
            runs.append(interp.run(t.target, t.call.args, ep.state))
    a, b = runs
    assert a.success and a.duration == b.duration and a.state == b.state
    with sqlite3.connect(db) as con:
        rows = con.execute("SELECT action, duration, source FROM observations "
                           "ORDER BY rowid").fetchall()
    # Seven primitives, each committed as it finished; the second run gave the same ones.
    assert [r[0] for r in rows[:7]] == ["goto", "find", "opengripper", "grasp", "pickup",
                                        "carry", "place"]
    assert rows[:7] == rows[7:]
    assert all(r[2] == "drake" and r[1] > 0 for r in rows)
    assert sum(r[1] for r in rows[:7]) == pytest.approx(a.duration)


def test_execute_command_records_and_writes_a_replay(tmp_path: Path) -> None:
    db, html = str(tmp_path / "x.db"), str(tmp_path / "replay.html")
    result = CliRunner().invoke(cli, ["execute", "fetch(robot, screw1, caddy)", "--seed", "2",
                                      "--db", db, "--record", html, "--json"])
    assert result.exit_code == 0, result.output
    data = document(result.stdout)
    assert data["schema"] == "selfassess.execution/1" and data["backend"] == "drake"
    assert len(data["observations"]) >= 1 and data["recorded_into"] == db
    with ExperienceStore(db, create=False) as store:
        assert store.count() == len(data["observations"])
    text = Path(html).read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>") or "<html" in text[:200]
    assert "src=\"http" not in text  # self-contained: opens without network
    assert "animation" in text  # the recorded episode, not a still scene


def test_execute_refuses_what_the_arena_cannot_do(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delitem(REGISTRY, "deliver-onboard")
    result = CliRunner().invoke(cli, ["execute", "assemble-onboard(robot, caddy)",
                                      "--db", str(tmp_path / "x.db")])
    assert result.exit_code == 2
    assert result.stderr.startswith("selfassess: the arena cannot execute deliver-onboard "
                                    "(in assemble-onboard)")
    assert not (tmp_path / "x.db").exists()  # nothing written


def test_training_on_the_arena_resumes(tmp_path: Path) -> None:
    db = str(tmp_path / "train.db")
    args = ["train", "--backend", "drake", "--fetches", "1", "--assembles", "0",
            "--parts", "screw1,largegear", "--seed", "3", "--db", db]
    first = CliRunner().invoke(cli, args)
    assert first.exit_code == 0, first.output
    assert first.stdout.startswith("ran 2 episode(s) (0 already recorded)")
    with ExperienceStore(db, create=False) as store:
        n = store.count()
        episodes = store.episodes()
    assert episodes == {"paper-drake-3-00000", "paper-drake-3-00001"}
    again = CliRunner().invoke(cli, args)
    assert again.stdout.startswith("ran 0 episode(s) (2 already recorded)")
    with ExperienceStore(db, create=False) as store:
        assert store.count() == n  # nothing run twice, nothing lost


def test_execute_a_plan_in_monitor_mode(tmp_path: Path) -> None:
    plan = tmp_path / "fetch.plan"
    plan.write_text("(goTo robot smallgear caddy)\n(find robot smallgear)\n"
                    "(openGripper robot)\n(pickup robot smallgear)\n"
                    "(carry robot smallgear caddy)\n(place robot smallgear caddy)\n")
    problem = tmp_path / "fetch.pddl"
    problem.write_text("(define (problem fetch-small) (:domain fetchit)\n"
                       "  (:objects robot - agent caddy - container)\n"
                       "  (:init (at robot caddy) (hand-empty robot))\n"
                       "  (:goal (in smallgear caddy)))\n")
    result = CliRunner().invoke(cli, ["execute", "--plan", str(plan), "--problem", str(problem),
                                      "--seed", "1", "--mode", "monitor", "--json"])
    assert result.exit_code == 0, result.output
    data = document(result.stdout)
    assert data["mode"] == "monitor" and data["recorded_into"] is None
    steps = [o["action"] for o in data["observations"]]
    # pickup grasps by itself here (its third pre-condition): no grasp step was planned.
    assert steps[:4] == ["goto", "find", "opengripper", "pickup"]
    assert data["trace"]["label"].startswith("plan")
    assert data["duration"] == pytest.approx(sum(o["duration"] for o in data["observations"]))
    # The seeded run succeeds, and its last state shows why.
    assert data["success"] is True
    assert "in(smallgear, caddy)" in data["state"]


def test_evaluate_compares_and_resumes(tmp_path: Path) -> None:
    out = tmp_path / "ev"
    args = ["evaluate", "fetch(robot, screw1, caddy)", "--runs", "2", "--simulations", "200",
            "--out", str(out), "--json"]
    first = CliRunner().invoke(cli, args)
    assert first.exit_code == 0, first.output
    data = document(first.stdout)
    assert data["actual"]["runs"] == 2 and data["expected"]["runs"] == 200
    assert data["experience"].startswith("embedded arena training")
    # Besides the Monte-Carlo interval, the interval the experience allows, and whether
    # the actual one meets it.
    lo, hi = data["expected"]["posterior"]["success_interval"]
    assert 0 <= lo <= hi <= 1 and isinstance(data["actual_overlaps_posterior"], bool)
    lines = (out / "actual.jsonl").read_text().splitlines()
    assert len(lines) == 2
    # The paper's figures and the report, beside the runs, named relative to where they are
    # (so that a result reads the same on every machine).
    names = set(data["files"])
    assert all((out / f).is_file() for f in names)
    assert names == {"fig-locations.png", "fig-locations.svg", "fig-durations.png",
                     "fig-durations.svg", "report.html"}
    assert "Table III" in (out / "report.html").read_text(encoding="utf-8")
    with ExperienceStore(str(out / "eval.db"), create=False) as store:
        n = store.count()
        assert n >= 2 and not list(store.observations(tag="train"))  # kept out of learning
    again = CliRunner().invoke(cli, args)
    assert document(again.stdout) == data  # resumed: nothing ran twice
    assert (out / "actual.jsonl").read_text().splitlines() == lines
    with ExperienceStore(str(out / "eval.db"), create=False) as store:
        assert store.count() == n


def test_a_suite_evaluates_each_entry_and_resumes(tmp_path: Path) -> None:
    """The suite runner on a suite of one fetch with 2 runs: a smoke of 1 run, then the
    suite (its one more run), then again (nothing runs); the summary and the report."""
    import json

    suite = tmp_path / "tiny.json"
    suite.write_text(json.dumps({
        "schema": "selfassess.suite/1", "name": "tiny", "description": "one fetch",
        "seed_block": {"first": 15001, "last": 15099, "why": "the calibration suite's"},
        "entries": [{"name": "screw1", "task": "fetch(robot, screw1, caddy)",
                     "problem": "problems/fetch-screw1.pddl", "runs": 2, "seed": 15001}]}))
    out = tmp_path / "out"
    args = ["evaluate", "--suite", str(suite), "--out", str(out), "--simulations", "200",
            "--json"]
    runs = out / "screw1" / "actual.jsonl"

    smoke = document(CliRunner().invoke(cli, [*args, "--suite-runs", "1"]).stdout)
    assert smoke["runs_cap"] == 1 and not smoke["complete"]
    (smoke_run,) = runs.read_text().splitlines()

    first = CliRunner().invoke(cli, args)
    assert first.exit_code == 0, first.output
    data = document(first.stdout)
    lines = runs.read_text().splitlines()
    assert len(lines) == 2 and lines[0] == smoke_run  # the smoke's run kept, not re-run
    assert data["complete"] and data["runs_cap"] is None
    (entry,) = data["entries"]
    assert entry["runs"] == 2 and entry["seed"] == 15001
    assert [json.loads(x)["episode"] for x in lines] == [
        "eval-fetch-robot--screw1--caddy-strict-15001-0000",
        "eval-fetch-robot--screw1--caddy-strict-15001-0001"]
    assert data["pooled"]["runs"] == 2 and data["pooled"]["chi2"]["df"] == 1
    kept = json.loads((out / "screw1" / "entry.json").read_text())
    assert document(json.dumps(kept["evaluation"]))["actual"]["runs"] == 2
    assert (out / "screw1" / "report.html").exists()
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "Calibration suite tiny" in page and page.count("data:image/png;base64,") == 1
    assert document((out / "suite.json").read_text()) == data

    again = CliRunner().invoke(cli, args)
    assert document(again.stdout) == data  # finished: skipped, nothing ran twice
    assert runs.read_text().splitlines() == lines


def _corrupt(station) -> None:  # type: ignore[no-untyped-def]
    """Make the plant's state non-finite, as a diverging contact solve does: the caddy's
    position becomes NaN (the plant's own setters refuse it; the state vector does not)."""
    plant = station.plant
    ctx = plant.GetMyMutableContextFromRoot(station.simulator.get_mutable_context())
    x = ctx.get_discrete_state_vector().CopyToVector()
    x[plant.GetBodyByName("caddy").floating_positions_start() + 4] = np.nan
    ctx.get_mutable_discrete_state_vector().SetFromVector(x)


@pytest.mark.parametrize("mode", ["strict", "monitor"])
def test_a_non_finite_simulator_state_ends_the_step_not_the_command(
        fetchit: Domain, fetchit_problem: Problem, mode: str) -> None:
    """SceneGraph's 'non-finite value' during a step (seen in an evaluation's deliver) is a
    failure of that step with the named mode simulator-fault; the episode ends there, the
    observations before it are recorded and none from it on."""
    from selfassess.executive.episodes import Episodes

    parsed = parse_task(FETCH, fetchit_problem)
    runner = Episodes(fetchit, fetchit_problem, parsed, backend="drake", mode=mode,  # type: ignore[arg-type]
                      tag="test")
    recorded: list[str] = []

    def record(obs):  # type: ignore[no-untyped-def]
        recorded.append(obs.action)
        if len(recorded) == 2:  # after the find: the next step (opengripper) diverges
            _corrupt(next(iter(runner.arenas._stations.values())))

    run, _wall, notes = runner.run(np.random.default_rng([5, 0]), record=record,
                                   episode="fault-test")
    assert recorded == ["goto", "find"]
    assert not run.success
    assert run.root is not None and run.root[-1] == "3:opengripper(robot)"
    if mode == "strict":
        assert run.reason == "success condition not met: simulator-fault"
        assert run.stop == run.root
    else:  # monitor semantics goes on to the step that cannot start (docs/reference/semantics.md)
        assert run.stop is not None and run.stop[-1] == "4:grasp(robot, largegear)"
        assert run.reason == "pre-condition not met: gripper-open(robot)"
    assert [loc for loc, _ in notes] == [f"{FETCH} / 3:opengripper(robot)"]
    assert "non-finite" in notes[0][1] and notes[0][1].startswith("simulator-fault: ")
    # The next episode on the same station starts from a finite state (its reset set the
    # robot's joints into the diverged one and failed).
    st = next(iter(runner.arenas._stations.values()))
    st.reset(np.random.default_rng([5, 1]))
    assert np.all(np.isfinite(st.plant.GetPositions(st.plant_context)))


def test_a_state_that_diverges_at_the_end_of_a_step_is_not_observed(
        fetchit: Domain, fetchit_problem: Problem,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A solve that diverges in a step's last moments raises nothing within the step: the
    state is checked before it is observed, so the step fails as simulator-fault and no
    atom is read off the non-finite state (nor does a geometry query end the command)."""
    from selfassess.executive.episodes import Episodes

    find = REGISTRY["find"]

    def diverging_find(arena, args):  # type: ignore[no-untyped-def]
        find(arena, args)
        _corrupt(arena.station)

    monkeypatch.setitem(REGISTRY, "find", diverging_find)
    parsed = parse_task(FETCH, fetchit_problem)
    runner = Episodes(fetchit, fetchit_problem, parsed, backend="drake", mode="strict",
                      tag="test")
    recorded: list[str] = []
    run, _wall, notes = runner.run(np.random.default_rng([5, 0]),
                                   record=lambda obs: recorded.append(obs.action),
                                   episode="late-fault-test")
    assert recorded == ["goto"]
    assert not run.success and run.reason == "success condition not met: simulator-fault"
    assert run.root is not None and run.root[-1] == "2:find(robot, largegear)"
    assert [loc for loc, _ in notes] == [f"{FETCH} / 2:find(robot, largegear)"]
    assert "non-finite" in notes[0][1]
