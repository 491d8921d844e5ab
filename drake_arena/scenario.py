"""The arena layout, read from YAML into typed dataclasses (a typo fails at load).

Drake's ``yaml_load_typed`` reads the file into these classes and refuses keys they do not
declare, the way Drake's own scenario files are read.
"""

# No `from __future__ import annotations` here: Drake's YAML reader needs the field types
# themselves, not their names.
import dataclasses as dc
import math
import os
from importlib import resources

from selfassess.domains.errors import DomainError, Position


@dc.dataclass
class Arena:
    """The walled square floor."""

    size: float = 3.05
    wall_height: float = 0.6
    wall_thickness: float = 0.05


@dc.dataclass
class Pose2:
    """A pose on the floor: position (m) and heading (rad)."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0


LIP_WALL = 0.01  # m: thickness of the tray's lip


@dc.dataclass
class Tray:
    """The tray on the robot's base that the caddy rides on, welded to the base.

    ``x``, ``y``: where the caddy's centre stands on it, in the base's frame (x ahead);
    ``z``: the height of its top above the floor; ``yaw``: the caddy's heading on it
    against the base's (a quarter turn: the caddy's +y, where its gears and screws go, faces
    the robot as at the caddy table); ``pocket``: the inner side of the square its lip
    encloses; ``lip``: the lip's height; ``thickness``: the plate's; ``mass`` (kg)."""

    x: float = 0.48
    y: float = 0.0
    z: float = 0.10
    yaw: float = 1.5708
    pocket: float = 0.285
    lip: float = 0.012
    thickness: float = 0.02


@dc.dataclass
class Robot:
    """A Fetch-like mobile manipulator: dimensions, limits, starting pose."""

    base_radius: float = 0.2795
    base_height: float = 0.36
    base_mass: float = 70.0
    nav_speed: float = 0.35
    nav_accel: float = 0.35
    turn_speed: float = 1.5
    turn_accel: float = 0.8
    torso_travel: float = 0.386
    torso_speed: float = 0.1
    shoulder_height: float = 0.726
    upper_arm: float = 0.352
    forearm: float = 0.321
    wrist: float = 0.137
    arm_joint_speed: float = 1.25
    finger_travel: float = 0.05
    finger_speed: float = 0.05
    finger_force: float = 60.0
    start: Pose2 = dc.field(default_factory=Pose2)
    tray: Tray = dc.field(default_factory=Tray)


@dc.dataclass
class Table:
    """A table: centre on the floor, heading, extents and the height of its top."""

    name: str = ""
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    length: float = 0.92
    width: float = 0.46
    height: float = 0.785


@dc.dataclass
class Station:
    """Where the robot stands for one location of the domain."""

    name: str = ""
    table: str = ""
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0


@dc.dataclass
class Part:
    """A part: shape, extents (m), mass (kg), where on which table it lies (``yaw`` is its
    heading in the table's frame), and ``slot``: where it goes in the caddy (x, y in the
    caddy's frame, and the height of its bottom above the caddy's floor)."""

    name: str = ""
    shape: str = "box"
    size: list[float] = dc.field(default_factory=lambda: [0.05, 0.05, 0.05])
    mass: float = 0.1
    table: str = ""
    along: float = 0.0
    across: float = 0.0
    yaw: float = 0.0
    jitter: float = 0.0
    slot: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])


@dc.dataclass
class Caddy:
    """The caddy: an open box with compartments and a handle to grasp it by."""

    name: str = "caddy"
    table: str = ""
    size: list[float] = dc.field(default_factory=lambda: [0.235, 0.235, 0.128])
    wall: float = 0.006
    mass: float = 0.6
    handle_height: float = 0.08
    # How far from its place on the map a run sets the caddy down (m, across and along its
    # table; rad): the robot perceives the caddy before it places into it or delivers it.
    jitter: float = 0.01
    yaw_jitter: float = 0.05


@dc.dataclass
class Sensing:
    """The robot's errors and fixed costs where a real robot spends time thinking.

    ``perception_xy``/``perception_z``: standard deviation (m) of a part's position as
    ``find`` perceives it, in the robot's frame; ``perception_caddy_xy`` and ``perception_yaw``:
    of the caddy's position (m) and heading (rad) as the robot perceives it before placing
    into it or delivering it (a box of 23 cm fitted to the depth image, more closely than a
    part of 3 cm);
    ``fov``/``range``: what the head camera sees (rad across, m);
    ``localization_xy``/``localization_yaw``: standard deviation of where the base really
    stops against where it believes it is; ``perception_time`` and ``planning_time``: mean
    seconds of a perception and of planning one motion, each drawn from a gamma distribution
    of shape ``time_shape`` (standard deviation: mean divided by its square root)."""

    perception_xy: float = 0.01
    perception_z: float = 0.005
    perception_caddy_xy: float = 0.005
    perception_yaw: float = 0.02
    fov: float = 1.2
    range: float = 1.3
    localization_xy: float = 0.02
    localization_yaw: float = 0.025
    perception_time: float = 2.0
    planning_time: float = 0.8
    time_shape: float = 3.0


@dc.dataclass
class Scenario:
    """Everything the station is built from."""

    arena: Arena = dc.field(default_factory=Arena)
    time_step: float = 0.01
    robot: Robot = dc.field(default_factory=Robot)
    tables: list[Table] = dc.field(default_factory=list)
    stations: list[Station] = dc.field(default_factory=list)
    parts: list[Part] = dc.field(default_factory=list)
    caddy: Caddy = dc.field(default_factory=Caddy)
    sensing: Sensing = dc.field(default_factory=Sensing)

    def part(self, name: str) -> "Part":
        """The part called ``name``."""
        for p in self.parts:
            if p.name == name:
                return p
        raise DomainError(f"unknown part '{name}'; parts: "
                          f"{', '.join(sorted(p.name for p in self.parts))}")

    def table(self, name: str) -> "Table":
        """The table called ``name``."""
        for t in self.tables:
            if t.name == name:
                return t
        raise DomainError(f"unknown table '{name}'; tables: "
                          f"{', '.join(sorted(t.name for t in self.tables))}")

    def station(self, name: str) -> "Station":
        """Where the robot stands for location ``name``."""
        for s in self.stations:
            if s.name == name:
                return s
        raise DomainError(f"no station for location '{name}'; stations: "
                          f"{', '.join(sorted(s.name for s in self.stations))}")


SHAPES = ("box", "cylinder")


def default_scenario_path() -> str:
    """The bundled FetchIt! scenario."""
    return str(resources.files("selfassess.drake_arena") / "fetchit.yaml")


def load_scenario(path: str | None = None) -> Scenario:
    """Read and check a scenario file (the bundled FetchIt! one by default)."""
    from pydrake.common.yaml import yaml_load_typed

    path = path or default_scenario_path()
    if not os.path.isfile(path):
        raise DomainError(f"no scenario file '{path}'", Position(path, 1, 1))
    try:
        scenario: Scenario = yaml_load_typed(schema=Scenario, filename=path)
    except (RuntimeError, ValueError, TypeError, KeyError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DomainError(f"cannot read the scenario: {msg}", Position(path, 1, 1)) from exc
    _check(scenario, path)
    return scenario


def _check(s: Scenario, path: str) -> None:
    where = Position(path, 1, 1)
    names = {t.name for t in s.tables}
    items: list[Station | Part | Caddy] = [*s.stations, *s.parts, s.caddy]
    for item in items:
        if item.table not in names:
            raise DomainError(f"'{item.name}' stands at unknown table '{item.table}'; tables: "
                              f"{', '.join(sorted(names))}", where)
    for p in s.parts:
        if p.shape not in SHAPES:
            raise DomainError(f"part '{p.name}' has shape '{p.shape}'; valid: "
                              f"{', '.join(SHAPES)}", where)
        if len(p.slot) != 3:
            raise DomainError(f"part '{p.name}' needs a slot of three numbers (x, y, z in "
                              "the caddy)", where)
        if len(p.size) != 3 or min(p.size) <= 0 or p.mass <= 0:
            raise DomainError(f"part '{p.name}' needs three positive extents and a positive "
                              "mass", where)
    _check_tray(s, where)


def _check_tray(s: Scenario, where: Position) -> None:
    tray, r = s.robot.tray, s.robot
    if tray.pocket <= max(s.caddy.size[:2]):
        raise DomainError(f"the tray's pocket ({tray.pocket:g} m) must be wider than the "
                          f"caddy ({max(s.caddy.size[:2]):g} m)", where)
    # The caddy stands below the base's top: beside the base, not in it. The nearest point
    # of the plate (the pocket and its lip, turned by the tray's yaw) to the base's centre.
    half = tray.pocket / 2 + LIP_WALL
    c, s_ = math.cos(tray.yaw), math.sin(tray.yaw)
    u, v = -(c * tray.x + s_ * tray.y), -(-s_ * tray.x + c * tray.y)  # the centre, tray frame
    near = math.hypot(max(abs(u) - half, 0.0), max(abs(v) - half, 0.0))
    if near < r.base_radius:
        raise DomainError(f"the tray reaches into the base: its plate comes {near:.3f} m from "
                          f"the base's centre, and must stay at least {r.base_radius:g} m "
                          "(the base's radius) from it", where)
