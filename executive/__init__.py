"""The executive: what the robot does with its assessments.

Above the assessor and the arena, below the public API and the CLI: the candidates a job
chooses between (ranking, racing, risk-aware costs), the episodes that execute a task with
their events, recovery and replanning, the main job, training, evaluation against the
arena, explanations of executed runs, and the questions asked in the paper's words. The
public API (``selfassess``) and the CLI are both made of these calls.
"""
