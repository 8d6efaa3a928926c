"""Closed-loop simulation of a planner on a scenario, the run description, run metrics, warm-up."""
