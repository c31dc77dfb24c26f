"""Sequencing: the visiting order that minimizes the sum of the transfer times.

* :mod:`~planner.sequencing.sequencer` is the memetic genetic algorithm on an asymmetric
  matrix (open or closed tours, a fixed start);
* :mod:`~planner.sequencing.kernels` holds its compiled (numba) local-search kernels;
* :mod:`~planner.sequencing.gtsp` chooses one candidate of every cluster with the order (each
  point's IK configuration and spin);
* :mod:`~planner.sequencing.exact` is Held-Karp for small instances, and tour costs;
* :mod:`~planner.sequencing.constraints` holds the order constraints every solver above takes
  (``constraints=``): precedence, contiguous groups, an order of groups, with their checks,
  a repair and a constrained nearest-neighbour order;
* :mod:`~planner.sequencing.stop` holds the stopping criteria.

May import: the foundation modules only (it works on matrices, not on robots).
"""
