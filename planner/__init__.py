"""Plans: reading and writing the common plan file format, checking plans against a domain."""

from selfassess.planner.planfile import Plan, check_plan, plan_script, read_plan, write_plan

__all__ = ["Plan", "check_plan", "plan_script", "read_plan", "write_plan"]
