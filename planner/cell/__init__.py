"""The cell: the solids around the robot, the robot's own collision geometry, and clearance.

* :mod:`~planner.cell.meshes` reads and hardens STL (binary, ASCII) and OBJ meshes (bounded size
  and triangle count, finite vertices, no degenerate whole mesh; content-addressed ids) and
  builds coal's geometry of them;
* :mod:`~planner.cell.files` reads the small text files a task names for its cell (the SRDF);
* :mod:`~planner.cell.shapes` reads the task document's ``cell`` objects and the robot's
  ``tool_geometry`` (box, sphere, cylinder, capsule, halfspace, mesh; URDF conventions) into
  frozen :class:`~planner.cell.shapes.CellObject` values;
* :mod:`~planner.cell.robot_geometry` builds the robot's collision geometry on its reduced model
  from the URDF ``<collision>`` elements and the tool shapes, the self-collision pairs (adjacent,
  rigid, SRDF and reference-contact pairs excluded) and the motion bounds (levers) per geometry;
* :mod:`~planner.cell.clearance` joins them in a
  :class:`~planner.cell.clearance.CollisionWorld`: signed distances for batches of
  configurations, and a continuous check along a joint path that misses nothing between samples;
* :mod:`~planner.cell.pairs` is collision as a constraint of one transfer: a picklable
  :class:`~planner.cell.pairs.CollisionSpec` of a task's world (rebuilt once per worker process,
  keyed by its content), each pair's :class:`~planner.cell.pairs.PairCollision` (the ends'
  objects, positions and lift directions, the contact rule), the search's proxy and the exact
  check of a candidate path.

The plan uses them through :mod:`planner.collision`. Units are SI (m, rad).

May import: the foundation modules (``planner.exceptions``, ``planner.params``,
``planner.types``, ``planner.document``) and :mod:`planner.kinematics`. Nothing above it.
pinocchio, coal and scipy are imported inside functions, on use.
"""
