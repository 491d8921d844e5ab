"""Assessments as results, their figures and reports, comparisons of expected with actual runs,
calibration, intervals and summaries of the experience."""
