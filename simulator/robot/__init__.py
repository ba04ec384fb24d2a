"""The robot: URDF models with sidecar specs, kinematic motion in pybullet, contact with the rock."""
