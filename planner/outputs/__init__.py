"""Outputs of a finished plan: controller programs and pictures.

* :mod:`~planner.outputs.export` writes the cycle as joint set-points (URScript, CSV);
* :mod:`~planner.outputs.plot` draws the plan (matplotlib).

May import: everything below it (the pipeline modules ``planner.result``, ``planner.legs``, and
the subpackages). Nothing imports it but the facade.
"""
