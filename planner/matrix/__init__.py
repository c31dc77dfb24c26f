"""The T_ij matrix: minimum transfer times between task points.

* :mod:`~planner.matrix.fill` computes pairs (over any ``concurrent.futures.Executor``), stores
  and reuses them by content key, and holds the :class:`~planner.matrix.fill.TransferMatrix`;
* :mod:`~planner.matrix.lazy` computes exact times only where the schedule needs them, with
  optimistic estimates elsewhere;
* :mod:`~planner.matrix.executors` builds the executors (serial, process pool).

May import: :mod:`planner.timing`, :mod:`planner.kinematics` and the foundation modules.
"""
