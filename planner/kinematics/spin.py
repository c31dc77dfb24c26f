"""The spin conventions of a pose target: the approach axis, spin 0, the target rotation at a spin.

A pose target (:class:`~planner.kinematics.pose_target.PoseTarget`) puts the tool's *approach
axis* ``a`` (a unit vector of the tool frame: its z-axis by default, or x, y or any vector) on a
base-frame axis ``n``; the rotation of the tool about ``n`` is its *spin*. This module says what
spin 0 is and which tool rotation a spin means. Angles of the public functions are deg, vectors
are base frame unless said otherwise.

Spin
----
The spin angle ψ (deg) is measured about ``n`` (right-handed) from a *reference direction* ``r₀``
in the plane normal to ``n``:

* ``r₀`` is the base-frame x-axis projected onto the plane normal to ``n`` when
  ``|n_x| <= |n_y|``, else the base-frame y-axis projected (the one of the two most perpendicular
  to ``n``, x on a tie; its projection is never shorter than 1/√2), normalized; a target may give
  its own ``spin_reference`` (a base-frame vector, projected the same way) instead.
* The tool-frame *reference vector* ``b`` is the first of the tool's x, y, z axes most
  perpendicular to ``a``, projected onto the plane normal to ``a``: tool x for ``a = z`` (the
  default), tool y for ``a = x``, tool x for ``a = y``.
* At spin ψ the tool's ``b`` points along ``r(ψ) = cos ψ r₀ + sin ψ (n × r₀)``: the target
  rotation is ``R(ψ) = [n, r(ψ), n × r(ψ)] · [a, b, a × b]ᵀ`` (:func:`target_rotation`). With the
  default tool z approach and a vertical axis ``n = ±z``, spin 0 is the tool x-axis along base x.
* The spin of any tool rotation ``R`` whose axis ``R a`` is tilted from ``n`` (inside a cone) is
  that of ``Rmin · R``, where ``Rmin`` is the smallest rotation taking ``R a`` back onto ``n``
  (:func:`measure_spin_deg`).

"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from planner.exceptions import IKError
from planner.kinematics.pose_target import unit_vector
from planner.kinematics.rotations import min_rotation
from planner.types import FloatArray

if TYPE_CHECKING:
    from planner.kinematics.pose_target import PoseTarget

__all__ = [
    "ApproachAxis",
    "approach_vectors",
    "measure_spin_deg",
    "spin_reference",
    "target_rotation",
    "target_rotations",
]

ApproachAxis = str | Sequence[float] | FloatArray
"""The tool's approach axis: ``"x"``, ``"y"``, ``"z"`` (optionally signed) or a tool vector."""

_EYE3 = np.eye(3)


def approach_vectors(approach_axis: ApproachAxis = "z") -> tuple[FloatArray, FloatArray]:
    """The tool-frame approach axis ``a`` and spin reference vector ``b`` (both (3,), unit).

    ``approach_axis`` is ``"x"``, ``"y"``, ``"z"`` (optionally signed, ``"-z"``) or a vector of
    the tool frame. ``b`` is the first of the tool's x, y, z axes most perpendicular to ``a``,
    projected onto the plane normal to ``a``.

    Raises
    ------
    IKError
        An unknown axis name, or a malformed or zero vector (``field`` ``"approach_axis"``).
    """
    if isinstance(approach_axis, str):
        name = approach_axis.strip().lower()
        sign = -1.0 if name.startswith("-") else 1.0
        name = name.lstrip("+-")
        if name not in ("x", "y", "z"):
            raise IKError(
                f"approach_axis must be 'x', 'y', 'z' or a vector of the tool frame, "
                f"got {approach_axis!r}",
                field="approach_axis",
                value=approach_axis,
            )
        a = sign * _EYE3["xyz".index(name)]
    else:
        a = unit_vector("approach_axis", approach_axis, field_name="approach_axis")
    k = int(np.argmin(np.abs(a) + 1e-12 * np.arange(3)))
    b = _EYE3[k] - float(_EYE3[k] @ a) * a
    return np.asarray(a, dtype=float), np.asarray(b / np.linalg.norm(b), dtype=float)


def spin_reference(axis: npt.ArrayLike, reference: npt.ArrayLike | None = None) -> FloatArray:
    """(3,) the base-frame direction of spin 0 for a target axis (see the module docstring).

    Parameters
    ----------
    axis
        (3,) the target axis ``n`` (need not be unit).
    reference
        (3,) a base-frame direction to project instead of the default base x or y.

    Raises
    ------
    IKError
        A malformed or zero vector, or a reference parallel to the axis.
    """
    n = unit_vector("axis", axis, field_name="axis")
    if reference is None:
        e = _EYE3[0] if abs(n[0]) <= abs(n[1]) else _EYE3[1]
    else:
        e = unit_vector("spin_reference", reference, field_name="spin_reference")
    r = e - float(e @ n) * n
    norm = float(np.linalg.norm(r))
    if norm < 1e-6:
        raise IKError("spin_reference must not be parallel to axis", field="spin_reference")
    return np.asarray(r / norm, dtype=float)


def target_rotation(
    target: PoseTarget, spin_deg: float, approach_axis: ApproachAxis = "z"
) -> FloatArray:
    """(3, 3) the tool rotation (base frame) that puts the approach axis on the target axis at
    spin ``spin_deg``: ``[n, r(ψ), n × r(ψ)] · [a, b, a × b]ᵀ``.

    Parameters
    ----------
    target
        The target.
    spin_deg
        The spin, deg.
    approach_axis
        The tool's approach axis (:func:`approach_vectors`).
    """
    a, b = approach_vectors(approach_axis)
    return np.asarray(target_rotations(target, np.array([float(spin_deg)]), a, b)[0])


def target_rotations(
    target: PoseTarget, spins_deg: FloatArray, a: FloatArray, b: FloatArray
) -> FloatArray:
    """The target rotations of one target at many spins (:func:`target_rotation`, batched).

    Parameters
    ----------
    target
        The target (its axis and spin reference are read).
    spins_deg
        (s,) spins, deg.
    a, b
        (3,) the tool-frame approach axis and reference vector (:func:`approach_vectors`).

    Returns
    -------
    FloatArray
        (s, 3, 3) tool rotations in the base frame.
    """
    n = target.axis
    r0 = spin_reference(n, target.spin_reference)
    r1 = np.cross(n, r0)
    psi = np.radians(spins_deg)
    r = np.cos(psi)[:, None] * r0 + np.sin(psi)[:, None] * r1  # (s, 3)
    world = np.stack([np.broadcast_to(n, r.shape), r, np.cross(n, r)], axis=2)  # (s, 3, 3)
    tool = np.stack([a, b, np.cross(a, b)], axis=1)  # columns a, b, a×b
    return np.asarray(world @ tool.T, dtype=float)


def measure_spin_deg(
    target: PoseTarget, rotation: npt.ArrayLike, approach_axis: ApproachAxis = "z"
) -> float:
    """The spin (deg, in (-180, 180]) of a tool rotation about the target axis.

    The rotation's approach axis may be tilted from the target axis: the spin is that of the
    rotation brought back onto the axis by the smallest rotation (see the module docstring).

    Parameters
    ----------
    target
        The target (its axis and spin reference).
    rotation
        (3, 3) a tool rotation in the base frame.
    approach_axis
        The tool's approach axis (:func:`approach_vectors`).
    """
    R = np.asarray(rotation, dtype=float).reshape(3, 3)
    a, b = approach_vectors(approach_axis)
    n = target.axis
    back = min_rotation((R @ a)[None], n[None])[0]
    bw = back @ R @ b
    r0 = spin_reference(n, target.spin_reference)
    psi = math.degrees(math.atan2(float(bw @ np.cross(n, r0)), float(bw @ r0)))
    return 180.0 if psi <= -180.0 else psi
