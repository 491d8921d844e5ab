"""SDFormat models of the arena, authored from the scenario: primitive shapes only.

Drake's remote model packages cannot be fetched on these machines, so nothing here depends on
them. Contact follows the station's design: finger pads and parts are compliant hydroelastic,
tables, walls, floor and caddy rigid hydroelastic (two rigid bodies touching, the caddy on its
table, fall back to point contact). Arm links are visual only: the arm does not collide.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from selfassess.drake_arena.scenario import LIP_WALL, Arena, Caddy, Part, Robot, Table, Tray

PART_MODULUS = 5e6  # Pa: a stiff plastic part, soft enough for a smooth contact patch
PAD_MODULUS = 2e6  # Pa: rubber finger pads
FRICTION_PART = 0.8
FRICTION_TABLE = 0.5
# s/m, Hunt-Crossley: at 3 s/m a flat part chattered on its table at the 10 ms step
DISSIPATION = 10.0


def _fmt(*xs: float) -> str:
    return " ".join(f"{x:.6g}" for x in xs)


def _inertia_box(m: float, sx: float, sy: float, sz: float) -> tuple[float, float, float]:
    return (m * (sy * sy + sz * sz) / 12, m * (sx * sx + sz * sz) / 12,
            m * (sx * sx + sy * sy) / 12)


def _inertia_cylinder(m: float, r: float, h: float) -> tuple[float, float, float]:
    side = m * (3 * r * r + h * h) / 12
    return (side, side, m * r * r / 2)


def _inertial(m: float, ixx: float, iyy: float, izz: float, pose: str = "0 0 0 0 0 0") -> str:
    return (f"<inertial><pose>{pose}</pose><mass>{m:.6g}</mass><inertia><ixx>{ixx:.6g}</ixx>"
            f"<iyy>{iyy:.6g}</iyy><izz>{izz:.6g}</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz>"
            "</inertia></inertial>")


def _rigid(mu: float, hint: float | None = None) -> str:
    res = "" if hint is None else \
        f"<drake:mesh_resolution_hint>{hint:.6g}</drake:mesh_resolution_hint>"
    return (f"<drake:proximity_properties><drake:rigid_hydroelastic/>{res}"
            f"<drake:mu_dynamic>{mu}</drake:mu_dynamic><drake:mu_static>{mu}</drake:mu_static>"
            "</drake:proximity_properties>")


def _compliant(modulus: float, mu: float, hint: float) -> str:
    return (f"<drake:proximity_properties><drake:compliant_hydroelastic/>"
            f"<drake:hydroelastic_modulus>{modulus:.6g}</drake:hydroelastic_modulus>"
            f"<drake:mesh_resolution_hint>{hint:.6g}</drake:mesh_resolution_hint>"
            f"<drake:hunt_crossley_dissipation>{DISSIPATION}</drake:hunt_crossley_dissipation>"
            f"<drake:mu_dynamic>{mu}</drake:mu_dynamic><drake:mu_static>{mu}</drake:mu_static>"
            "</drake:proximity_properties>")


def _box(name: str, size: tuple[float, float, float], pose: str, color: str,
         contact: str | None) -> str:
    geom = f"<geometry><box><size>{_fmt(*size)}</size></box></geometry>"
    out = (f"<visual name='{name}_visual'><pose>{pose}</pose>{geom}<material><diffuse>{color}"
           "</diffuse></material></visual>")
    if contact is not None:
        out += f"<collision name='{name}'><pose>{pose}</pose>{geom}{contact}</collision>"
    return out


def _sdf(model: str, body: str, static: bool = False) -> str:
    return (f"<?xml version='1.0'?><sdf version='1.9' xmlns:drake='http://drake.mit.edu'>"
            f"<model name='{model}'>{'<static>true</static>' if static else ''}{body}"
            "</model></sdf>")


def arena_sdf(a: Arena) -> str:
    """The floor and four walls (static)."""
    half = a.size / 2
    t, h = a.wall_thickness, a.wall_height
    grey = "0.8 0.8 0.8 1"
    link = "<link name='arena'>"
    link += _box("floor", (a.size + 2 * t, a.size + 2 * t, 0.05), "0 0 -0.025 0 0 0",
                 "0.55 0.55 0.5 1", _rigid(FRICTION_TABLE))
    for name, x, y, sx, sy in (("wall_north", 0, half + t / 2, a.size + 2 * t, t),
                               ("wall_south", 0, -half - t / 2, a.size + 2 * t, t),
                               ("wall_east", half + t / 2, 0, t, a.size),
                               ("wall_west", -half - t / 2, 0, t, a.size)):
        link += _box(name, (sx, sy, h), f"{_fmt(x, y, h / 2)} 0 0 0", grey,
                     _rigid(FRICTION_TABLE))
    return _sdf("arena", link + "</link>", static=True)


def table_sdf(t: Table) -> str:
    """A table: its top collides; legs are drawn only."""
    top = 0.03
    link = f"<link name='{t.name}'><pose>{_fmt(t.x, t.y, 0)} 0 0 {t.yaw:.6g}</pose>"
    link += _box("top", (t.length, t.width, top), f"0 0 {t.height - top / 2:.6g} 0 0 0",
                 "0.72 0.58 0.42 1", _rigid(FRICTION_TABLE))
    for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        x, y = sx * (t.length / 2 - 0.03), sy * (t.width / 2 - 0.03)
        link += _box(f"leg{i}", (0.04, 0.04, t.height - top),
                     f"{_fmt(x, y, (t.height - top) / 2)} 0 0 0", "0.3 0.3 0.3 1", None)
    return _sdf(t.name, link + "</link>", static=True)


def part_sdf(p: Part) -> str:
    """A part as a free body; its frame is at the centre of its bounding box."""
    sx, sy, sz = p.size
    # The coarsest mesh Drake makes of the shape: every face of a contact surface is a
    # contact constraint for the solver, and parts resting on tables were most of the cost
    # of a step (6 resting parts: 3.8x real time at the finest hint, 7.9x at this one).
    hint = 2 * sx if p.shape == "cylinder" else max(min(sx, sy, sz) / 2, 0.004)
    contact = _compliant(PART_MODULUS, FRICTION_PART, hint)
    color = "0.85 0.75 0.2 1" if p.shape == "cylinder" else "0.25 0.45 0.8 1"
    if p.shape == "cylinder":
        r = sx / 2
        inertia = _inertia_cylinder(p.mass, r, sz)
        geom = f"<geometry><cylinder><radius>{r:.6g}</radius><length>{sz:.6g}</length>" \
               "</cylinder></geometry>"
    else:
        inertia = _inertia_box(p.mass, sx, sy, sz)
        geom = f"<geometry><box><size>{_fmt(sx, sy, sz)}</size></box></geometry>"
    link = (f"<link name='{p.name}'>{_inertial(p.mass, *inertia)}"
            f"<visual name='visual'>{geom}<material><diffuse>{color}</diffuse></material>"
            f"</visual><collision name='collision'>{geom}{contact}</collision></link>")
    return _sdf(p.name, link)


@dataclass(frozen=True)
class CaddyLayout:
    """Where the caddy's handle is, in its own frame (origin at the centre of its floor's
    underside): the grasp point near the top of the handle post."""

    handle: tuple[float, float, float]


HANDLE = 0.025  # m: the handle post's square cross-section
DIVIDER = 0.045  # m: height of the low dividers


def caddy_layout(c: Caddy) -> CaddyLayout:
    """The handle post stands in the middle and rises ``handle_height`` above the walls."""
    return CaddyLayout((0.0, 0.0, c.size[2] + c.handle_height - 0.02))


def caddy_sdf(c: Caddy) -> str:
    """The caddy: a floor, four walls, two low dividers along y that make a compartment on
    each side for the long gearbox parts (from the far wall to the row near the robot,
    where the gears and screws go), and a handle post in the middle, to grasp from above.
    The post is thin so that a hand placing parts around it does not meet it."""
    lx, ly, lz = c.size
    w = c.wall
    blue = "0.2 0.3 0.7 1"
    mu = FRICTION_TABLE
    body = _box("floor", (lx, ly, w), f"0 0 {w / 2:.6g} 0 0 0", blue, _rigid(mu))
    inner = ly / 2 - w
    near = 0.035  # where the dividers stop, short of the row nearest the robot (+y)
    length = inner + near
    for name, x, y, sx, sy, h in (("wall_px", lx / 2 - w / 2, 0, w, ly, lz),
                                  ("wall_nx", -lx / 2 + w / 2, 0, w, ly, lz),
                                  ("wall_py", 0, ly / 2 - w / 2, lx, w, lz),
                                  ("wall_ny", 0, -ly / 2 + w / 2, lx, w, lz),
                                  ("divider_p", 0.045, near - length / 2, w, length, DIVIDER),
                                  ("divider_n", -0.045, near - length / 2, w, length, DIVIDER)):
        body += _box(name, (sx, sy, h), f"{_fmt(x, y, h / 2)} 0 0 0", blue, _rigid(mu))
    top = lz + c.handle_height
    body += _box("handle", (HANDLE, HANDLE, top), f"0 0 {top / 2:.6g} 0 0 0", blue, _rigid(mu))
    inertia = _inertia_box(c.mass, lx, ly, lz)
    link = (f"<link name='{c.name}'>{_inertial(c.mass, *inertia, pose=f'0 0 {lz / 3:.6g} 0 0 0')}"
            f"{body}</link>")
    return _sdf(c.name, link)


# --- the robot ---------------------------------------------------------------------------------

ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "upperarm_roll", "elbow_flex", "wrist_flex",
              "wrist_roll")
BASE_JOINTS = ("base_x", "base_y", "base_yaw")
FINGER_JOINTS = ("left_finger", "right_finger")
SHOULDER_FORWARD = 0.117  # the shoulder's offset ahead of the base's centre, as on Fetch
PALM = 0.06  # wrist roll joint to the palm face
FINGER = (0.05, 0.012, 0.03)  # length (reach), thickness, height of a finger pad


def _joint(name: str, kind: str, parent: str, child: str, axis: str, lower: float,
           upper: float, effort: float, velocity: float, pose: str = "0 0 0 0 0 0") -> str:
    where = "" if parent == "world" else f"<pose relative_to='{parent}'>{pose}</pose>"
    return (f"<joint name='{name}' type='{kind}'><parent>{parent}</parent><child>{child}"
            f"</child>{where}<axis><xyz>{axis}</xyz><limit>"
            f"<lower>{lower:.6g}</lower><upper>{upper:.6g}</upper><effort>{effort:.6g}</effort>"
            f"<velocity>{velocity:.6g}</velocity></limit></axis></joint>")


def _link(name: str, mass: float, inertia: tuple[float, float, float], visuals: str,
          pose: str = "0 0 0 0 0 0", inertial_pose: str = "0 0 0 0 0 0",
          relative_to: str = "") -> str:
    rel = f" relative_to='{relative_to}'" if relative_to else ""
    return (f"<link name='{name}'><pose{rel}>{pose}</pose>"
            f"{_inertial(mass, *inertia, pose=inertial_pose)}{visuals}</link>")


def robot_sdf(r: Robot) -> str:
    """A Fetch-like mobile manipulator.

    The base rides on actuated x, y and yaw joints (a holonomic stand-in for the
    differential drive); a torso lift carries a 6-DoF arm (pan, lift, roll, elbow, wrist
    flex, wrist roll) whose zero pose points straight ahead; the parallel-jaw gripper's two
    fingers are prismatic and force-limited.
    """
    grey, dark, orange = "0.85 0.85 0.85 1", "0.25 0.25 0.25 1", "0.95 0.5 0.1 1"
    body = ""
    body += _link("base_x_link", 1.0, (0.01, 0.01, 0.01), "")
    body += _link("base_y_link", 1.0, (0.01, 0.01, 0.01), "", relative_to="base_y")
    base_inertia = _inertia_cylinder(r.base_mass, r.base_radius, r.base_height)
    base_geom = (f"<geometry><cylinder><radius>{r.base_radius:.6g}</radius><length>"
                 f"{r.base_height:.6g}</length></cylinder></geometry>")
    base_pose = f"0 0 {r.base_height / 2:.6g} 0 0 0"
    # The wheels are not modelled: the base's collision shape rides 2 cm above the floor, so
    # that it meets tables and walls but never drags on the floor.
    lifted = f"0 0 {r.base_height / 2 + 0.02:.6g} 0 0 0"
    base_vis = (f"<visual name='base_visual'><pose>{base_pose}</pose>{base_geom}<material>"
                f"<diffuse>{grey}</diffuse></material></visual>"
                f"<collision name='base'><pose>{lifted}</pose>{base_geom}"
                f"{_rigid(FRICTION_TABLE, 0.05)}</collision>")
    body += _link("base", r.base_mass, base_inertia, base_vis + _tray(r.tray),
                  inertial_pose=base_pose, relative_to="base_yaw")
    body += (f"<frame name='tray' attached_to='base'><pose relative_to='base'>"
             f"{_fmt(r.tray.x, r.tray.y, r.tray.z)} 0 0 {r.tray.yaw:.6g}</pose></frame>")
    torso_h = r.shoulder_height - r.base_height
    torso_vis = _box("torso", (0.18, 0.3, torso_h), f"-0.05 0 {torso_h / 2:.6g} 0 0 0", grey,
                     None)
    body += _link("torso", 10.0, _inertia_box(10.0, 0.18, 0.3, torso_h), torso_vis,
                  inertial_pose=f"0 0 {torso_h / 2:.6g} 0 0 0", relative_to="torso_lift")
    # Arm links, each drawn as a box from its joint to the next.
    seg = {"shoulder_pan_link": 0.0, "shoulder_lift_link": r.upper_arm / 2,
           "upperarm_roll_link": r.upper_arm / 2, "elbow_flex_link": r.forearm / 2,
           "wrist_flex_link": r.forearm / 2, "wrist_roll_link": r.wrist}
    for name, length in seg.items():
        vis = _box(name, (max(length, 0.06), 0.07, 0.07), f"{length / 2:.6g} 0 0 0 0 0",
                   orange if "roll" in name else grey, None) if length else ""
        body += _link(name, 1.5, _inertia_box(1.5, max(length, 0.06), 0.07, 0.07), vis,
                      inertial_pose=f"{length / 2:.6g} 0 0 0 0 0",
                      relative_to=name.removesuffix("_link"))
    palm = _box("palm", (0.04, 0.12, 0.05), "0.02 0 0 0 0 0", dark, _rigid(FRICTION_PART))
    body += _link("gripper", 0.3, _inertia_box(0.3, 0.04, 0.12, 0.05), palm,
                  relative_to="gripper_mount")
    pad = _compliant(PAD_MODULUS, 1.0, 0.004)
    for side in FINGER_JOINTS:
        vis = _box(side, FINGER, f"{FINGER[0] / 2:.6g} 0 0 0 0 0", dark, pad)
        body += _link(f"{side}_link", 0.05, _inertia_box(0.05, *FINGER), vis, relative_to=side)
    return _sdf("robot", body + "".join(_robot_joints(r, torso_h)))


def _robot_joints(r: Robot, torso_h: float) -> list[str]:
    """The robot's joints: the base's x, y and yaw, the torso lift, the arm's six, the
    gripper's mount and its two fingers."""
    return [
        _joint("base_x", "prismatic", "world", "base_x_link", "1 0 0", -2, 2, 2000,
               r.nav_speed * 3),
        _joint("base_y", "prismatic", "base_x_link", "base_y_link", "0 1 0", -2, 2, 2000,
               r.nav_speed * 3),
        _joint("base_yaw", "revolute", "base_y_link", "base", "0 0 1", -10, 10, 500,
               r.turn_speed * 2),
        _joint("torso_lift", "prismatic", "base", "torso", "0 0 1", 0, r.torso_travel, 1000,
               r.torso_speed * 2, pose=f"0 0 {r.base_height:.6g} 0 0 0"),
        _joint("shoulder_pan", "revolute", "torso", "shoulder_pan_link", "0 0 1", -1.6, 1.6,
               100, r.arm_joint_speed * 2, pose=f"{SHOULDER_FORWARD} 0 {torso_h:.6g} 0 0 0"),
        _joint("shoulder_lift", "revolute", "shoulder_pan_link", "shoulder_lift_link",
               "0 1 0", -1.22, 1.52, 150, r.arm_joint_speed * 2),
        _joint("upperarm_roll", "revolute", "shoulder_lift_link", "upperarm_roll_link",
               "1 0 0", -math.pi, math.pi, 60, r.arm_joint_speed * 2,
               pose=f"{r.upper_arm / 2:.6g} 0 0 0 0 0"),
        _joint("elbow_flex", "revolute", "upperarm_roll_link", "elbow_flex_link", "0 1 0",
               -2.25, 2.25, 60, r.arm_joint_speed * 2, pose=f"{r.upper_arm / 2:.6g} 0 0 0 0 0"),
        _joint("wrist_flex", "revolute", "elbow_flex_link", "wrist_flex_link", "0 1 0",
               -2.18, 2.18, 40, r.arm_joint_speed * 2, pose=f"{r.forearm:.6g} 0 0 0 0 0"),
        _joint("wrist_roll", "revolute", "wrist_flex_link", "wrist_roll_link", "1 0 0",
               -math.pi, math.pi, 20, r.arm_joint_speed * 2),
        f"<joint name='gripper_mount' type='fixed'><parent>wrist_roll_link</parent><child>"
        f"gripper</child><pose relative_to='wrist_roll_link'>{r.wrist:.6g} 0 0 0 0 0</pose>"
        "</joint>",
        _joint("left_finger", "prismatic", "gripper", "left_finger_link", "0 1 0", 0,
               r.finger_travel, r.finger_force, r.finger_speed * 2,
               pose=f"0.04 {FINGER[1] / 2:.6g} 0 0 0 0"),
        _joint("right_finger", "prismatic", "gripper", "right_finger_link", "0 -1 0", 0,
               r.finger_travel, r.finger_force, r.finger_speed * 2,
               pose=f"0.04 {-FINGER[1] / 2:.6g} 0 0 0 0"),
    ]


def _tray(t: Tray) -> str:
    """The tray, as geometry of the base's own link (rigidly part of it; its mass is
    counted in the base's): a plate ahead of the base whose top is the frame ``tray`` (at the
    pocket's centre, turned as the caddy stands on it), and a low lip around the pocket.
    Rigid, like the tables: the caddy on it is two rigid bodies touching, point contact."""
    side = t.pocket + 2 * LIP_WALL
    colour = "0.35 0.35 0.4 1"
    c, s = math.cos(t.yaw), math.sin(t.yaw)

    def at(x: float, y: float, z: float) -> str:  # a pose in the tray's frame, in the base's
        return f"{_fmt(t.x + c * x - s * y, t.y + s * x + c * y, t.z + z)} 0 0 {t.yaw:.6g}"

    out = _box("tray_plate", (side, side, t.thickness), at(0, 0, -t.thickness / 2), colour,
               _rigid(FRICTION_TABLE))
    edge = t.pocket / 2 + LIP_WALL / 2
    for name, x, y, sx, sy in (("tray_lip_px", edge, 0, LIP_WALL, side),
                               ("tray_lip_nx", -edge, 0, LIP_WALL, side),
                               ("tray_lip_py", 0, edge, t.pocket, LIP_WALL),
                               ("tray_lip_ny", 0, -edge, t.pocket, LIP_WALL)):
        out += _box(name, (sx, sy, t.lip), at(x, y, t.lip / 2), colour, _rigid(FRICTION_TABLE))
    return out
