"""The Drake arena: a FetchIt! manipulation station that executes plans and scripts.

The layout is data (``fetchit.yaml``, read by :mod:`selfassess.drake_arena.scenario`); the
robot, tables, parts and caddy are authored here from primitive shapes
(:mod:`selfassess.drake_arena.models`), since Drake's remote model packages cannot be
fetched; :mod:`selfassess.drake_arena.station` builds the MultibodyPlant with hydroelastic
contact and the joint PD control that trajectories drive.
"""

# The arena's behaviour version: experience recorded in the arena names it in its
# provenance, and a change to the physics, the models or the executors that changes what an
# episode does increments it.
ARENA_VERSION = 4
