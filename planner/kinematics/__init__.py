"""Kinematics: the robot model and where the tool can be.

The robot model:

* :mod:`~planner.kinematics.urdf` reads and hardens URDF text (size, depth, limits);
* :mod:`~planner.kinematics.robot` builds the :class:`~planner.kinematics.robot.Robot` from it
  with pinocchio (active and locked joints, tool frame, limit arrays);
* :mod:`~planner.kinematics.inspection` reports what a URDF gives and what a plan would use.

The tool frame's kinematics, shared by both IKs:

* :mod:`~planner.kinematics.rotations`: batched rotation geometry (cross products, skew matrices,
  log and minimal rotations);
* :mod:`~planner.kinematics.chain`: the chain from the base to the tool, by pinocchio one
  configuration at a time (:class:`~planner.kinematics.chain.Kinematics`) and batched in numpy
  (:class:`~planner.kinematics.chain.Chain`), with the joint-coordinate helpers;
* :mod:`~planner.kinematics.tool`: the tool frame's forward kinematics, once (``tool_pose``,
  ``forward_position``, ``forward_pose``);
* :mod:`~planner.kinematics.branches`: the branch labels of position and pose solutions;
* :mod:`~planner.kinematics.solver`: what the two solvers share (their Levenberg-Marquardt
  constants, seed checks, message lengths).

Position IK (a point, the orientation free):

* :mod:`~planner.kinematics.ik` solves it (every branch of a point);
* :mod:`~planner.kinematics.choice` chooses one configuration per point and solves a whole task.

Pose IK (a position and an approach axis, every branch at every spin sample):

* :mod:`~planner.kinematics.pose_target`: targets, parameters and results;
* :mod:`~planner.kinematics.spin`: the spin conventions (approach vectors, spin 0, the target
  rotation at a spin);
* :mod:`~planner.kinematics.pose_ik`: the batched search.

Inside the folder a module imports only the ones listed before it, and no ``_name`` crosses a
module. May import: the foundation modules at the top of the package (``planner.exceptions``,
``planner.params``, ``planner.types``, ``planner.document``). Nothing above it.
"""
