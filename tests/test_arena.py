"""The Drake arena's foundation: the scenario as data, the authored models, the station."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from conftest import need

need("drake", "pydrake")

from selfassess.domains.errors import DomainError
from selfassess.drake_arena.scenario import default_scenario_path, load_scenario
from selfassess.drake_arena.station import (
    ROBOT_JOINTS,
    Station,
    _trapezoid,
    base_path,
)

pytestmark = pytest.mark.drake

# The FetchIt! facts: extents (m) and masses (kg) of the official simulation's parts.
PARTS = {"screw1": ((0.030, 0.030, 0.061), 0.059), "smallgear": ((0.034, 0.034, 0.044), 0.057),
         "largegear": ((0.064, 0.064, 0.115), 0.238),
         "gearboxtop": ((0.170, 0.056, 0.032), 0.228),
         "gearboxbottom": ((0.170, 0.039, 0.052), 0.371)}


@pytest.fixture(scope="module")
def scenario():  # type: ignore[no-untyped-def]
    return load_scenario()


def test_scenario_follows_the_fetchit_facts(scenario) -> None:  # type: ignore[no-untyped-def]
    assert scenario.arena.size == pytest.approx(3.05)
    assert len(scenario.tables) == 6
    assert all(t.height == pytest.approx(0.785) and (t.length, t.width) == (0.92, 0.46)
               for t in scenario.tables)
    for name, (size, mass) in PARTS.items():
        part = next(p for p in scenario.parts if p.name == name)
        assert tuple(part.size) == size and part.mass == mass
    assert tuple(scenario.caddy.size) == (0.235, 0.235, 0.128)
    assert 2 * scenario.robot.base_radius == pytest.approx(0.559)
    # The tables leave about 2 m x 2 m to drive in.
    half = scenario.arena.size / 2 - scenario.arena.wall_thickness
    free = 2 * (half - max(t.width for t in scenario.tables))
    assert free == pytest.approx(2.0, abs=0.1)


def test_every_domain_location_has_a_station(scenario, fetchit) -> None:  # type: ignore[no-untyped-def]
    locations = {o for o, t in fetchit.constants.items()
                 if fetchit.is_subtype(t, "location")} | {"caddy"}
    assert locations <= {s.name for s in scenario.stations}


def test_a_typo_fails_at_load(tmp_path: Path) -> None:
    bad = tmp_path / "arena.yaml"
    bad.write_text(Path(default_scenario_path()).read_text().replace("height: 0.785",
                                                                     "heigth: 0.785", 1))
    with pytest.raises(DomainError, match=r"arena.yaml:1:1: cannot read the scenario: The "
                       r"fields \['heigth'\] were unknown"):
        load_scenario(str(bad))


@pytest.mark.parametrize(("edit", "message"), [
    ("pocket: 0.285", "the tray's pocket (0.2 m) must be wider than the caddy (0.235 m)"),
    ("x: 0.48", "the tray reaches into the base: its plate comes 0.147 m from the base's "
                "centre, and must stay at least 0.2795 m"),
    # Diagonally ahead, the plate's corner is nearer than its sides: 0.209 m, where the
    # centre's distance less half the pocket (0.282 m) would have passed.
    ("x: 0.48, y: 0.0", "the tray reaches into the base: its plate comes 0.209 m from the "
                        "base's centre"),
])
def test_a_tray_that_cannot_hold_the_caddy_fails_at_load(tmp_path: Path, edit: str,
                                                         message: str) -> None:
    bad = tmp_path / "arena.yaml"
    wrong = {"pocket: 0.285": "pocket: 0.2", "x: 0.48": "x: 0.3",
             "x: 0.48, y: 0.0": "x: 0.3, y: 0.3"}[edit]
    bad.write_text(Path(default_scenario_path()).read_text().replace(edit, wrong, 1))
    with pytest.raises(DomainError, match=rf"arena.yaml:1:1: {re.escape(message)}"):
        load_scenario(str(bad))


@pytest.fixture(scope="module")
def station(scenario):  # type: ignore[no-untyped-def]
    return Station(scenario)


def test_diagram_structure(station) -> None:  # type: ignore[no-untyped-def]
    plant = station.plant
    assert plant.num_actuated_dofs(station.robot) == len(ROBOT_JOINTS) == 12
    names = {plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices()}
    assert names == set(ROBOT_JOINTS)
    assert plant.get_desired_state_input_port(station.robot).size() == 24
    assert plant.time_step() == pytest.approx(0.01)
    for p in station.parts:
        assert plant.HasBodyNamed(p.name)
    assert plant.HasBodyNamed("caddy")


def test_parts_rest_on_their_tables_by_hydroelastic_contact(station) -> None:  # type: ignore[no-untyped-def]
    station.reset(np.random.default_rng(3))
    start = {p.name: station.pose(p.name).translation() for p in station.parts}
    station.wait(1.0)
    for p in station.parts:
        # A real hydroelastic contact surface, not a silent fallback to point contact.
        assert station.touching(p.name, f"{p.table}::top") == "hydroelastic", p.name
        moved = np.linalg.norm(station.pose(p.name).translation() - start[p.name])
        assert moved < 0.01, (p.name, moved)  # settles the 5 mm drop, then stays
    # Two rigid bodies (caddy and table) touch through point contact, as documented.
    assert station.touching("caddy", "caddy_table") == "point"


def test_same_seed_same_placement(scenario) -> None:  # type: ignore[no-untyped-def]
    a = Station(scenario, parts=["largegear"])
    b = Station(scenario, parts=["largegear"])
    a.reset(np.random.default_rng(11))
    b.reset(np.random.default_rng(11))
    assert np.array_equal(a.pose("largegear").GetAsMatrix4(), b.pose("largegear").GetAsMatrix4())
    b.reset(np.random.default_rng(12))
    assert not np.array_equal(a.pose("largegear").GetAsMatrix4(),
                              b.pose("largegear").GetAsMatrix4())


def test_trapezoid_timing() -> None:
    # 1 m at 0.35 m/s with 0.35 m/s²: 1 s up, 1 s down, 0.65 m at cruise.
    assert _trapezoid(1.0, 0.35, 0.35) == pytest.approx(2 + 0.65 / 0.35)
    # Too short to reach cruise speed: a triangle profile.
    assert _trapezoid(0.1, 0.35, 0.35) == pytest.approx(2 * math.sqrt(0.1 / 0.35))


def test_base_drives_to_a_station(scenario) -> None:  # type: ignore[no-untyped-def]
    st = Station(scenario, parts=["largegear"])
    st.reset(np.random.default_rng(1))
    q = st.robot_positions()
    goal = scenario.station("largegear")
    r = scenario.robot
    path = base_path(tuple(q[:3]), (goal.x, goal.y, goal.yaw), speed=r.nav_speed,
                     accel=r.nav_accel, turn_speed=r.turn_speed, turn_accel=r.turn_accel,
                     other=q[3:])
    st.follow(path)
    st.wait(0.5)
    end = st.robot_positions()
    assert math.hypot(end[0] - goal.x, end[1] - goal.y) < 0.01
    assert abs((end[2] - goal.yaw + math.pi) % (2 * math.pi) - math.pi) < 0.02
    # Simulated time is the robot's real motion: at least the straight-line drive at cruise.
    assert st.time > math.hypot(goal.x - q[0], goal.y - q[1]) / r.nav_speed


def test_gravity_compensation_holds_the_arm_out(scenario) -> None:  # type: ignore[no-untyped-def]
    st = Station(scenario, parts=["largegear"])
    st.reset(np.random.default_rng(0))
    q = st.robot_positions()
    for name in ("shoulder_lift", "elbow_flex", "wrist_flex"):
        q[ROBOT_JOINTS.index(name)] = 0.0  # straight out: the most torque gravity can ask
    st.set_robot_positions(q)
    st.commander.hold = q.copy()
    st.wait(1.0)
    assert np.max(np.abs(st.robot_positions() - q)) < 1e-3


@pytest.mark.parametrize("grasp", ["side", "top"])
def test_ik_reaches_the_large_gear(scenario, grasp: str) -> None:  # type: ignore[no-untyped-def]
    from selfassess.drake_arena.acting import STEP_IN
    from selfassess.drake_arena.motion import (
        P_GQ,
        ArmIK,
        side_grasp_rotation,
        top_grasp_rotation,
    )

    ik = ArmIK(scenario.robot)
    here = scenario.station("largegear")
    q = np.zeros(len(ROBOT_JOINTS))
    # From above, the robot steps in towards the table first.
    ahead = STEP_IN if grasp == "top" else 0.0
    q[:3] = (here.x + ahead * math.cos(here.yaw), here.y + ahead * math.sin(here.yaw), here.yaw)
    table = scenario.table("largegear_table")
    target = np.array([table.x, table.y, table.height + 0.0575 + (0.03 if grasp == "top"
                                                                   else 0.0)])
    R = side_grasp_rotation(here.yaw) if grasp == "side" else top_grasp_rotation(here.yaw)
    sol = ik.solve(q, target, R)
    assert sol is not None
    assert np.array_equal(sol[:3], q[:3])  # the base stays where it stands
    ctx = ik.plant.CreateDefaultContext()
    ik.plant.SetPositions(ctx, sol)
    X_WG = ik.plant.GetFrameByName("gripper").CalcPoseInWorld(ctx)
    # The position constraint is a box of ±3 mm on each axis.
    assert np.max(np.abs(X_WG.multiply(P_GQ) - target)) <= 0.003 + 1e-9
    again = ik.solve(q, target, R)
    assert again is not None and np.array_equal(again, sol)  # same request, same answer


def _pick(scenario, seed: int, part: str, *, top: bool):  # type: ignore[no-untyped-def]
    from selfassess.drake_arena.skills import Skills

    st = Station(scenario, parts=[part])
    st.reset(np.random.default_rng(seed))
    skills = Skills(st)
    info = next(p for p in scenario.parts if p.name == part)
    skills.drive_to(part)
    if top:
        from selfassess.drake_arena.acting import STEP_IN

        skills.step(STEP_IN)
    start = st.pose(part).translation().copy()
    aim = start + np.array([0.0, 0.0, 0.03 if top else 0.0])
    skills.grasp(info, aim, top=top)
    skills.lift(0.10)
    return st, start


@pytest.mark.parametrize("part,top", [("largegear", False), ("largegear", True),
                                      ("screw1", False)])
def test_a_grasp_lifts_the_part(scenario, part: str, top: bool) -> None:  # type: ignore[no-untyped-def]
    st, start = _pick(scenario, 7, part, top=top)
    # Held by friction between both force-limited pads, through hydroelastic contact.
    assert st.touching("left_finger", part) == "hydroelastic"
    assert st.touching("right_finger", part) == "hydroelastic"
    assert st.pose(part).translation()[2] - start[2] > 0.05
    assert st.touching(part, "_table") is None  # off the table


def test_an_episode_is_reproducible_bit_for_bit(scenario) -> None:  # type: ignore[no-untyped-def]
    a, _ = _pick(scenario, 8, "largegear", top=False)
    b, _ = _pick(scenario, 8, "largegear", top=False)
    assert a.time == b.time
    assert np.array_equal(a.pose("largegear").GetAsMatrix4(), b.pose("largegear").GetAsMatrix4())
    assert np.array_equal(a.robot_positions(), b.robot_positions())


def test_atoms_are_read_off_the_plant(scenario) -> None:  # type: ignore[no-untyped-def]
    from selfassess.domains.model import Atom
    from selfassess.drake_arena.observe import Observer
    from selfassess.drake_arena.skills import Skills

    st = Station(scenario, parts=["largegear"])
    st.reset(np.random.default_rng(7))
    seen = Observer(st, "robot", "caddy")
    seen.beliefs.location = "caddy"
    assert seen.atoms() == {Atom("at", ("robot", "caddy")), Atom("hand-empty", ("robot",))}
    skills = Skills(st)
    skills.drive_to("largegear")
    assert Atom("at", ("robot", "caddy")) not in seen.atoms()  # the base left the station
    seen.beliefs.location = "largegear"
    gear = next(p for p in scenario.parts if p.name == "largegear")
    where = st.pose("largegear").translation().copy()
    seen.beliefs.seen["largegear"] = where
    skills.set_fingers(0.045)
    assert {Atom("see", ("robot", "largegear")), Atom("gripper-open", ("robot",)),
            Atom("at", ("robot", "largegear"))} <= seen.atoms()
    skills.grasp(gear, where, top=False)
    grasped = seen.atoms()
    assert Atom("grasping", ("robot", "largegear")) in grasped
    assert Atom("holding", ("robot", "largegear")) not in grasped  # still on the table
    assert Atom("gripper-open", ("robot",)) not in grasped
    assert Atom("hand-empty", ("robot",)) not in grasped
    skills.lift(0.10)
    assert Atom("holding", ("robot", "largegear")) in seen.atoms()


def _in_caddy(st: Station, name: str, z: float, *, yaw: float = 0.0, tilt: float = 0.0,
              drop: float = 0.0) -> None:
    """Put part ``name`` over the caddy's centre of its near row (where the gears go), its
    centre ``z`` above the caddy's floor underside, turned by ``tilt`` about the caddy's x
    axis, falling at ``drop`` m/s."""
    from pydrake.all import RigidTransform, RollPitchYaw, SpatialVelocity

    X_WC = st.pose("caddy")
    body = st.plant.GetBodyByName(name)
    st.plant.SetFreeBodyPose(st.plant_context, body, RigidTransform(
        X_WC.rotation().multiply(RollPitchYaw(tilt, 0.0, yaw).ToRotationMatrix()),
        X_WC.multiply(np.array([-0.025, 0.075, z]))))
    st.plant.SetFreeBodySpatialVelocity(st.plant_context, body,
                                        SpatialVelocity(np.zeros(3), [0, 0, -drop]))


def test_bodies_that_touch_freeze_together(scenario) -> None:  # type: ignore[no-untyped-def]
    """A resting caddy under a part that has not come to rest stays live: frozen, its
    contacts filtered out, it would let the part sink through its floor. Bodies frozen
    together thaw together."""
    st = Station(scenario, parts=["largegear"])
    st.reset(np.random.default_rng(5))
    gear = scenario.part("largegear")
    floor = scenario.caddy.wall
    _in_caddy(st, "largegear", floor + gear.size[2] / 2 + 0.003)  # 3 mm above the floor
    assert st.freeze({"caddy"}) == set() and not st.frozen
    st.wait(1.0)
    rest = st.pose("caddy").inverse().multiply(st.pose("largegear").translation())[2]
    assert rest == pytest.approx(floor + gear.size[2] / 2, abs=0.002)  # on the floor
    assert st.freeze({"caddy", "largegear"}) == {"caddy", "largegear"} == st.frozen
    st.wait(0.5)
    st.thaw("caddy")  # the gear that rests in it comes to life with it
    assert not st.frozen
    st.wait(0.5)
    after = st.pose("caddy").inverse().multiply(st.pose("largegear").translation())[2]
    assert after == pytest.approx(rest, abs=0.002)
    # Nothing touches the screw table's part: it freezes on its own.
    lone = Station(scenario, parts=["screw1"])
    lone.reset(np.random.default_rng(5))
    assert lone.freeze({"screw1"}) == {"screw1"}

