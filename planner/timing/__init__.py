"""Timing: joint paths and the minimum time along them.

* :mod:`~planner.timing.path` holds the path protocol and the cubic Hermite path;
* :mod:`~planner.timing.timer` times a path with TOPP-RA under the torque and velocity limits,
  and verifies a trajectory at a fine time step;
* :mod:`~planner.timing.kernels` holds the compiled (numba) kernels of the fused TOPP-RA pass
  and the batched inverse dynamics it calls;
* :mod:`~planner.timing.transfer` optimizes one rest-to-rest transfer (the via points of its
  path), each candidate timed exactly;
* :mod:`~planner.timing.straight` follows a straight tool line (approach, retract) by IK and
  times it, optionally under a tool speed limit;
* :mod:`~planner.timing.joined` joins a retract, a transfer and an approach into one C1 path
  timed as one TOPP-RA problem, and splits its trajectory into the parts.

May import: :mod:`planner.kinematics` and the foundation modules. Nothing above it.
"""
