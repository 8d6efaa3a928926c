"""The robot's world: scenarios, the bridge, the reference path, the platform disturbance."""
