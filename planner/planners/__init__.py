"""Planners: the cycle protocol, the registry of planners by name, and each planner's method."""
