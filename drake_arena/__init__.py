"""The Drake arena: a FetchIt! manipulation station that executes plans and scripts.

The layout is data (``fetchit.yaml``, read by :mod:`selfassess.drake_arena.scenario`); the
robot, tables, parts and caddy are authored here from primitive shapes
(:mod:`selfassess.drake_arena.models`), since Drake's remote model packages cannot be
fetched; :mod:`selfassess.drake_arena.station` builds the MultibodyPlant with hydroelastic
contact and the joint PD control that trajectories drive.
"""
