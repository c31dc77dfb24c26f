"""Kinematics: the robot model and where the tool can be.

* :mod:`~planner.kinematics.urdf` reads and hardens URDF text (size, depth, limits);
* :mod:`~planner.kinematics.robot` builds the :class:`~planner.kinematics.robot.Robot` from it
  with pinocchio (active and locked joints, tool frame, limit arrays);
* :mod:`~planner.kinematics.inspection` reports what a URDF gives and what a plan would use;
* :mod:`~planner.kinematics.tool` is the tool frame's forward kinematics;
* :mod:`~planner.kinematics.ik` solves position IK (every branch of a point);
* :mod:`~planner.kinematics.pose_ik` solves pose IK (a position and an approach axis, every
  branch at every spin sample).

May import: the foundation modules at the top of the package (``planner.exceptions``,
``planner.params``, ``planner.types``, ``planner.document``). Nothing above it.
"""
