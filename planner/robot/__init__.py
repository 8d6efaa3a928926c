"""The robot: its rigid-body model (URDF via pinocchio), joint limits as velocity bounds, frames."""
