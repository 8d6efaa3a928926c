"""Distances from the robot's capsules and spheres to the bridge's convex polytopes and prisms."""
