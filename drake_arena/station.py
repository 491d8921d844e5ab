"""The FetchIt! manipulation station: a MultibodyPlant with hydroelastic contact, driven by
joint PD control in the plant that follows trajectories.

``Station`` builds the diagram from a scenario, places the parts (randomised within their
jitter by a seeded generator) and the robot, follows joint trajectories phase by phase, and
answers what the world looks like: body poses (``X_WB``, monogram notation), contacts, and
whether a pair of bodies really touches through hydroelastic contact.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.all import (
    AddMultibodyPlant,
    BasicVector,
    CollisionFilterDeclaration,
    DiagramBuilder,
    JointActuatorIndex,
    LeafSystem,
    MultibodyPlantConfig,
    Parser,
    PdControllerGains,
    PiecewisePolynomial,
    RigidTransform,
    RotationMatrix,
    Simulator,
)

from selfassess.drake_arena import models
from selfassess.drake_arena.scenario import Arena, Part, Scenario

# PD gains per joint group: stiff enough to track at the Fetch's speeds. A finger commanded
# shut squeezes with kp times how far the part holds it open, up to its 60 N force limit
# (4000 N/m: the limit on anything wider than 3 cm, 50 N on the caddy's handle).
GAINS = {"base": (4000.0, 800.0), "torso": (4000.0, 400.0), "arm": (600.0, 40.0),
         "finger": (4000.0, 60.0)}
SETTLE = 0.005  # m above the table a part is dropped from, so it starts just out of contact
SETTLE_TIME = 1.0  # s the world runs at a reset before the episode starts
TOUCH = 0.005  # m: bodies this close touch, or will once what lies on the other settles


def _group(joint: str) -> str:
    if joint.startswith("base"):
        return "base"
    if joint == "torso_lift":
        return "torso"
    return "finger" if joint.endswith("finger") else "arm"


ROBOT_JOINTS = (*models.BASE_JOINTS, "torso_lift", *models.ARM_JOINTS, *models.FINGER_JOINTS)


def raised_arm(q: np.ndarray) -> np.ndarray:
    """``q`` with the arm raised, as the paper's robot starts: the upper arm at its highest
    (70° up), the forearm and gripper straight up, clear of every table."""
    out = np.array(q, dtype=float)
    out[ROBOT_JOINTS.index("shoulder_lift")] = -1.22
    out[ROBOT_JOINTS.index("elbow_flex")] = -0.35
    out[ROBOT_JOINTS.index("wrist_flex")] = 0.0
    return out


class Commander(LeafSystem):  # type: ignore[misc]
    """Desired robot state from the trajectory of the current phase (held, not state:
    phases are set between simulation steps, which keeps a seeded episode reproducible)."""

    def __init__(self, order: Sequence[int], nq: int) -> None:
        super().__init__()
        self._order = np.asarray(order)
        self._nq = nq
        self.trajectory: PiecewisePolynomial | None = None
        self.hold = np.zeros(nq)
        self.DeclareVectorOutputPort("desired_state", 2 * len(order), self._calc)

    def _calc(self, context, output: BasicVector) -> None:  # type: ignore[no-untyped-def]
        t = context.get_time()
        if self.trajectory is None:
            q, v = self.hold, np.zeros(self._nq)
        else:
            q = self.trajectory.value(t).ravel()
            v = self.trajectory.EvalDerivative(t, 1).ravel()
            end = self.trajectory.end_time()
            if t >= end:
                v = np.zeros(self._nq)
        output.SetFromVector(np.concatenate([q[self._order], v[self._order]]))


class GravityCompensation(LeafSystem):  # type: ignore[misc]
    """Feed-forward joint torques that cancel gravity on the robot's own links (the real
    Fetch's controllers do the same), so that the PD gains only track the trajectory."""

    def __init__(self, robot_sdf: str, order: Sequence[int]) -> None:
        super().__init__()
        from pydrake.all import MultibodyPlant

        self._plant = MultibodyPlant(0.0)
        Parser(self._plant).AddModelsFromString(robot_sdf, "sdf")
        self._plant.Finalize()
        self._ctx = self._plant.CreateDefaultContext()
        self._index = [self._plant.GetJointByName(n).position_start() for n in ROBOT_JOINTS]
        self._order = list(order)
        n = self._plant.num_positions()
        self._state = self.DeclareVectorInputPort("robot_state", 2 * n)
        self.DeclareVectorOutputPort("feedforward", len(order), self._calc)

    def _calc(self, context, output: BasicVector) -> None:  # type: ignore[no-untyped-def]
        x = self._state.Eval(context)
        n = self._plant.num_positions()
        self._plant.SetPositions(self._ctx, x[:n])
        tau = -self._plant.CalcGravityGeneralizedForces(self._ctx)
        output.SetFromVector(np.array([tau[self._index[j]] for j in self._order]))


@dataclass(frozen=True)
class Contact:
    """One contact the plant reports: the two geometries and how they touch."""

    a: str
    b: str
    kind: str  # "hydroelastic" or "point"


class Station:
    """The arena as a simulation. ``parts`` restricts which parts are added (all by
    default): an episode that fetches one part need not simulate the others."""

    def __init__(self, scenario: Scenario, *, parts: Sequence[str] | None = None,
                 time_step: float | None = None, meshcat: object = None) -> None:
        self.scenario = scenario
        wanted = set(parts) if parts is not None else None
        self.parts: list[Part] = [p for p in scenario.parts if wanted is None or p.name in wanted]
        builder = DiagramBuilder()
        config = MultibodyPlantConfig(time_step=time_step or scenario.time_step,
                                      discrete_contact_approximation="lagged",
                                      contact_model="hydroelastic_with_fallback")
        plant, scene_graph = AddMultibodyPlant(config, builder)
        parser = Parser(plant)
        (self.robot,) = parser.AddModelsFromString(models.robot_sdf(scenario.robot), "sdf")
        parser.AddModelsFromString(models.arena_sdf(scenario.arena), "sdf")
        for t in scenario.tables:
            parser.AddModelsFromString(models.table_sdf(t), "sdf")
        for p in self.parts:
            parser.AddModelsFromString(models.part_sdf(p), "sdf")
        parser.AddModelsFromString(models.caddy_sdf(scenario.caddy), "sdf")
        for i in range(plant.num_actuators()):
            act = plant.get_joint_actuator(JointActuatorIndex(i))
            kp, kd = GAINS[_group(act.joint().name())]
            act.set_controller_gains(PdControllerGains(p=kp, d=kd))
        plant.Finalize()
        self._filter_self_collisions(plant, scene_graph)
        joints = [plant.GetJointByName(n, self.robot) for n in ROBOT_JOINTS]
        self._q_index = [j.position_start() for j in joints]
        first = min(plant.GetJointByName(n, self.robot).position_start() for n in ROBOT_JOINTS)
        # Actuator order of the desired-state port, as indices into ROBOT_JOINTS.
        order = []
        for i in range(plant.num_actuators()):
            name = plant.get_joint_actuator(JointActuatorIndex(i)).joint().name()
            order.append(ROBOT_JOINTS.index(name))
        self._first = first
        self.commander = builder.AddSystem(Commander(order, len(ROBOT_JOINTS)))
        builder.Connect(self.commander.get_output_port(),
                        plant.get_desired_state_input_port(self.robot))
        gravity = builder.AddSystem(GravityCompensation(models.robot_sdf(scenario.robot), order))
        builder.Connect(plant.get_state_output_port(self.robot), gravity.get_input_port())
        builder.Connect(gravity.get_output_port(), plant.get_actuation_input_port(self.robot))
        self.plant = plant
        self.scene_graph = scene_graph
        self.visualizer = None
        if meshcat is not None:
            from pydrake.all import MeshcatVisualizer, MeshcatVisualizerParams

            # Illustration geometry at 30 frames per second: enough for a smooth replay.
            self.visualizer = MeshcatVisualizer.AddToBuilder(
                builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=1 / 30))
        self.diagram = builder.Build()
        self._frozen: dict[str, object] = {}  # body -> its transient collision filter
        # frozen body -> the bodies it touched when frozen with them (they thaw together)
        self._links: dict[str, set[str]] = {}
        self._last_pose: dict[str, RigidTransform] = {}
        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)

    @staticmethod
    def _filter_self_collisions(plant, scene_graph) -> None:  # type: ignore[no-untyped-def]
        # The robot's own links never collide with one another (the real arm plans around
        # itself); its base, palm and fingers still collide with the world.
        robot = plant.GetModelInstanceByName("robot")
        geoms = plant.CollectRegisteredGeometries(plant.GetBodiesWeldedTo(plant.world_body())
                                                  [:0] + [plant.get_body(b) for b in
                                                          plant.GetBodyIndices(robot)])
        scene_graph.collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeWithin(geoms))

    # --- frozen bodies ---------------------------------------------------------------------
    def _geometries(self, body: str):  # type: ignore[no-untyped-def]
        from pydrake.all import GeometrySet

        return GeometrySet(self.plant.GetCollisionGeometriesForBody(
            self.plant.GetBodyByName(body)))

    def resting(self, body: str) -> bool:
        """Whether a free body has stayed put since the last time this was asked of it (or
        since the reset): within 2 mm and 0.05 rad. Displacement, not velocity: a body at
        rest on a compliant contact can chatter in place at a fair angular speed."""
        X = self.pose(body)
        last = self._last_pose.get(body)
        self._last_pose[body] = X
        if last is None:
            return False
        moved = np.linalg.norm(X.translation() - last.translation())
        turned = abs(last.rotation().InvertAndCompose(X.rotation()).ToAngleAxis().angle())
        return bool(moved < 2e-3 and turned < 0.05)

    def touching_pairs(self, margin: float = TOUCH) -> set[tuple[str, str]]:
        """The pairs of bodies (by name, each pair sorted) whose collision geometries lie
        within ``margin`` of each other now, among the geometries not filtered out (a
        frozen body touches nothing)."""
        sg_context = self.scene_graph.GetMyContextFromRoot(self.context)
        query = self.scene_graph.get_query_output_port().Eval(sg_context)
        inspector = query.inspector()
        out: set[tuple[str, str]] = set()
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(margin):
            a = self.plant.GetBodyFromFrameId(inspector.GetFrameId(pair.id_A)).name()
            b = self.plant.GetBodyFromFrameId(inspector.GetFrameId(pair.id_B)).name()
            if a != b:
                out.add((min(a, b), max(a, b)))
        return out

    def freeze(self, bodies: set[str]) -> set[str]:
        """Hold resting bodies where they are and stop computing their contacts; the ones
        frozen (already or now).

        Only for bodies that nothing can touch (the robot is at another table): they would
        stay where they rest, and resting contacts are most of what a step costs. A body
        touching one that moves on stays live: frozen, its contacts filtered out, it would
        no longer hold up what rests on it (a caddy frozen under parts that had not come to
        rest yet let them sink through its floor and, thawed, pushed them out through its
        walls). So bodies that touch are frozen together or not at all, and thawed
        together (:meth:`thaw`)."""
        static = {b.name() for b in self.plant.GetBodiesWeldedTo(self.plant.world_body())}
        pairs = self.touching_pairs()
        todo = set(bodies)
        while True:
            # A candidate touching a body that stays live (the robot included) stays live.
            blocked = {x for a, b in pairs for x, y in ((a, b), (b, a))
                       if x in todo and y not in static and y not in todo}
            if not blocked:
                break
            todo -= blocked
        for body in sorted(todo - set(self._frozen)):
            self._links[body] = {y for a, b in pairs for x, y in ((a, b), (b, a))
                                 if x == body and y in todo}
            self._freeze_one(body)
        return todo | set(self._frozen)

    def _freeze_one(self, body: str) -> None:
        from pydrake.all import CollisionFilterDeclaration, GeometrySet

        self.plant.GetBodyByName(body).Lock(self.plant_context)
        sg_context = self.scene_graph.GetMyMutableContextFromRoot(self.context)
        inspector = self.scene_graph.get_query_output_port().Eval(sg_context).inspector()
        everything = GeometrySet(inspector.GetAllGeometryIds())
        self._frozen[body] = self.scene_graph.collision_filter_manager(sg_context) \
            .ApplyTransient(CollisionFilterDeclaration().ExcludeBetween(
                self._geometries(body), everything))

    def thaw(self, body: str) -> None:
        """Let a frozen body move and touch again, and the bodies frozen touching it."""
        fid = self._frozen.pop(body, None)
        if fid is None:
            return
        self.plant.GetBodyByName(body).Unlock(self.plant_context)
        self.scene_graph.collision_filter_manager(
            self.scene_graph.GetMyMutableContextFromRoot(self.context)).RemoveDeclaration(fid)
        for other in sorted(self._links.pop(body, set())):
            self.thaw(other)

    @property
    def frozen(self) -> frozenset[str]:
        """The bodies frozen now."""
        return frozenset(self._frozen)

    # --- state -----------------------------------------------------------------------------
    def reset(self, rng: np.random.Generator) -> None:
        """Start an episode: the robot at its start pose with the arm raised, every part on
        its table within its jitter, the caddy on its table, settled for SETTLE_TIME."""
        self.context.SetTime(0.0)
        plant, pc = self.plant, self.plant_context
        # From the plant's default state, not the last episode's: a simulation that diverged
        # left it non-finite, and setting the robot's joints into it fails.
        plant.SetDefaultState(pc, pc.get_mutable_state())
        start = self.scenario.robot.start
        q = np.zeros(len(ROBOT_JOINTS))
        q[:3] = (start.x, start.y, start.yaw)
        q[:] = raised_arm(q)
        self.set_robot_positions(q)
        plant.SetVelocities(pc, np.zeros(plant.num_velocities()))
        for p in self.parts:
            plant.SetFreeBodyPose(pc, plant.GetBodyByName(p.name), self.part_start(p, rng))
        plant.SetFreeBodyPose(pc, plant.GetBodyByName(self.scenario.caddy.name),
                              self.caddy_start(rng))
        self.commander.trajectory = None
        self.commander.hold = q
        for body in list(self._frozen):
            self.thaw(body)
        self.simulator.Initialize()
        # Let the parts settle onto their tables; this also makes the plant's contact
        # results those of this episode (a discrete plant reports the last step's).
        self.simulator.AdvanceTo(SETTLE_TIME)
        self._last_pose = {b.name: self.pose(b.name) for b in self.parts}
        self._last_pose[self.scenario.caddy.name] = self.pose(self.scenario.caddy.name)

    def caddy_start(self, rng: np.random.Generator) -> RigidTransform:
        """X_WC at the start: on its table, within its jitter of its place on the map."""
        c = self.scenario.caddy
        t = self.scenario.table(c.table)
        dx, dy = rng.uniform(-c.jitter, c.jitter, size=2)
        yaw = t.yaw + float(rng.uniform(-c.yaw_jitter, c.yaw_jitter))
        return RigidTransform(RotationMatrix.MakeZRotation(yaw),
                              [t.x + dx, t.y + dy, t.height + SETTLE])

    def part_start(self, p: Part, rng: np.random.Generator) -> RigidTransform:
        """X_WP at the start: on its table, offset within its jitter, turned at random."""
        t = self.scenario.table(p.table)
        dx, dy = rng.uniform(-p.jitter, p.jitter, size=2)
        along, across = p.along + dx, p.across + dy
        c, s = math.cos(t.yaw), math.sin(t.yaw)
        x = t.x + c * along - s * across
        y = t.y + s * along + c * across
        yaw = t.yaw + p.yaw + (rng.uniform(-math.pi, math.pi) if p.shape == "cylinder"
                               else rng.uniform(-0.2, 0.2))
        return RigidTransform(RotationMatrix.MakeZRotation(yaw),
                              [x, y, t.height + p.size[2] / 2 + SETTLE])

    def robot_positions(self) -> np.ndarray:
        """Positions of ROBOT_JOINTS, in that order."""
        q = self.plant.GetPositions(self.plant_context)
        return np.array([q[i] for i in self._q_index])

    def commanded(self) -> np.ndarray:
        """Where the joints are commanded to be now (ROBOT_JOINTS order): what motions start
        from, so that fingers squeezing a part keep squeezing and the base keeps its pose."""
        return np.array(self.commander.hold, dtype=float)

    def set_robot_positions(self, q: np.ndarray) -> None:
        """Set the robot's joints (ROBOT_JOINTS order) directly, e.g. at a reset."""
        full = self.plant.GetPositions(self.plant_context).copy()
        for i, v in zip(self._q_index, q, strict=True):
            full[i] = v
        self.plant.SetPositions(self.plant_context, full)

    def finite(self) -> bool:
        """Whether the plant's whole state is finite. A contact solve can diverge in a
        step's last moments without any query failing; what is read off such a state
        (poses, contacts) is not the world's."""
        x = self.plant.GetMyContextFromRoot(self.context).get_discrete_state_vector()
        return bool(np.all(np.isfinite(x.CopyToVector())))

    @property
    def time(self) -> float:
        """Simulated seconds since the episode started."""
        return float(self.context.get_time())

    def pose(self, body: str) -> RigidTransform:
        """X_WB of a body by name."""
        return self.plant.EvalBodyPoseInWorld(self.plant_context, self.plant.GetBodyByName(body))

    # --- motion ----------------------------------------------------------------------------
    def follow(self, trajectory: PiecewisePolynomial) -> None:
        """Track a robot joint trajectory (ROBOT_JOINTS order) to its end; the trajectory is
        shifted in time to start now."""
        shifted = trajectory
        shifted.shiftRight(self.time - trajectory.start_time())
        self.commander.trajectory = shifted
        self.simulator.AdvanceTo(shifted.end_time())
        self.commander.hold = shifted.value(shifted.end_time()).ravel()

    def wait(self, seconds: float) -> None:
        """Let the world go on for ``seconds`` holding the last command."""
        self.simulator.AdvanceTo(self.time + seconds)

    # --- contact ---------------------------------------------------------------------------
    def contacts(self) -> list[Contact]:
        """Every contact the plant reports now, by geometry name."""
        results = self.plant.get_contact_results_output_port().Eval(self.plant_context)
        inspector = self.scene_graph.get_query_output_port().Eval(
            self.scene_graph.GetMyContextFromRoot(self.context)).inspector()
        out = []
        for i in range(results.num_hydroelastic_contacts()):
            surface = results.hydroelastic_contact_info(i).contact_surface()
            out.append(Contact(inspector.GetName(surface.id_M()),
                               inspector.GetName(surface.id_N()), "hydroelastic"))
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            out.append(Contact(self.plant.get_body(info.bodyA_index()).name(),
                               self.plant.get_body(info.bodyB_index()).name(), "point"))
        return out

    def touching(self, a: str, b: str) -> str | None:
        """How two bodies (or geometries, by name part) touch now: 'hydroelastic', 'point' or
        None."""
        for c in self.contacts():
            if (a in c.a and b in c.b) or (a in c.b and b in c.a):
                return c.kind
        return None


def overview_camera(arena: Arena) -> tuple[np.ndarray, np.ndarray]:
    """Where a viewer's camera overlooks the arena from: ``p_WC`` above and outside one
    corner, and the point ``p_WT`` it looks at, over the centre of the floor. Looking down
    at about 50° over the corner, no wall hides the floor or the tables (a view from the
    side lost the near half behind the near wall)."""
    half = arena.size / 2
    p_WC = np.array([-(half + 0.1), -(half + 0.1), 1.1 * arena.size])
    p_WT = np.array([0.0, 0.0, 0.4])
    return p_WC, p_WT


def base_path(start: tuple[float, float, float], goal: tuple[float, float, float], *,
              speed: float, accel: float, turn_speed: float, turn_accel: float,
              other: np.ndarray, dt: float = 0.05, reverse: bool = False) -> PiecewisePolynomial:
    """The base's motion from ``start`` to ``goal`` (x, y, yaw): turn to face the goal (away
    from it with ``reverse``: backing up), drive straight, turn to the goal's heading, each
    with a trapezoidal speed profile at the robot's limits. ``other`` holds the remaining
    joints still. Returns a cubic trajectory of every robot joint (ROBOT_JOINTS order)."""
    x0, y0, a0 = start
    x1, y1, a1 = goal
    dist = math.hypot(x1 - x0, y1 - y0)
    travel = math.atan2(y1 - y0, x1 - x0) if dist > 1e-3 else a0
    heading = _wrap(travel + math.pi) if reverse else travel
    phases = []
    yaw = a0
    for target in ((heading,) if dist > 1e-3 else ()) + (a1,):
        delta = _wrap(target - yaw)
        phases.append(("turn", yaw, yaw + delta, _trapezoid(abs(delta), turn_speed, turn_accel)))
        yaw += delta
        if target is heading and dist > 1e-3:
            phases.append(("drive", 0.0, dist, _trapezoid(dist, speed, accel)))
    times, knots = [0.0], [np.array([x0, y0, a0])]
    t = 0.0
    cur = np.array([x0, y0, a0])
    for kind, s0, s1, duration in phases:
        if duration < 1e-6:
            continue  # nothing to turn: no knots at the same instant
        steps = max(2, math.ceil(duration / dt))
        for k in range(1, steps + 1):
            frac = _profile(k / steps)
            if kind == "turn":
                point = np.array([cur[0], cur[1], s0 + (s1 - s0) * frac])
            else:
                d = s1 * frac
                point = np.array([x0 + d * math.cos(travel), y0 + d * math.sin(travel),
                                  cur[2]])
            times.append(t + duration * k / steps)
            knots.append(point)
        t += duration
        cur = knots[-1]
    if len(times) < 2:  # already there: hold still for a moment
        times.append(dt)
        knots.append(knots[-1])
    rows = [np.concatenate([k, other]) for k in knots]
    return PiecewisePolynomial.CubicShapePreserving(times, np.array(rows).T, True)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _trapezoid(distance: float, vmax: float, amax: float) -> float:
    """Time to cover ``distance`` from rest to rest at speed ``vmax``, acceleration ``amax``."""
    if distance <= 0:
        return 0.0
    ramp = vmax / amax
    if distance <= vmax * ramp:
        return 2 * math.sqrt(distance / amax)
    return 2 * ramp + (distance - vmax * ramp) / vmax


def _profile(u: float) -> float:
    """A smooth 0→1 progress (smoothstep): zero speed at both ends."""
    return u * u * (3 - 2 * u)
