"""The primitives' direction fields at a configuration and their Lie brackets.

Primitive ``i`` moves the joints along the field ``f_i(phi)`` (n,) [rad per
unit of tau], zero outside its ``m_b + 1`` joints. The reactionless
constraint is non-holonomic: the commutator of two primitives,

    i:e, j:e, -i:e, -j:e      (e of each, in this order)

ends ``e^2 [f_i, f_j] + O(e^3)`` away from where it started, with the Lie bracket

    [f_i, f_j] = Df_j f_i - Df_i f_j,

and it is reactionless like every primitive segment. Brackets span joint
directions no primitive does, so sequences of commutators reach end-effector
points that a few primitive segments do not. ``Df_i`` (n x n) is estimated
here by central differences of the rollout's own rate function (step
``h`` [rad]: error ``O(h^2)``, rounding ``O(eps / h)``), so the brackets are
those of the fields the rollout integrates.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..exceptions import SingularPrimitive
from ..rollout import RolloutBackend

#: Central-difference step of the field Jacobians [rad].
FIELD_DIFFERENCE_STEP = 1e-5


@dataclass(frozen=True, eq=False)
class LocalFields:
    """The fields and brackets at one configuration.

    Attributes:
        phi: (n,) the configuration [rad].
        fields: ``{i: f_i (n,)}`` of the positive primitive numbers that are not singular here.
        brackets: ``{(i, j): [f_i, f_j] (n,)}`` for ``i < j`` both regular [rad per unit of tau^2].
        ee_jacobian: ``J*`` (3, n): end-effector velocity per joint rate (world frame) [m/rad].
    """

    phi: np.ndarray
    fields: dict[int, np.ndarray]
    brackets: dict[tuple[int, int], np.ndarray]
    ee_jacobian: np.ndarray


def local_fields(
    rollout: RolloutBackend, phi: np.ndarray, primitives: Sequence[int], h: float = FIELD_DIFFERENCE_STEP
) -> LocalFields:
    """Fields, brackets and end-effector Jacobian of ``primitives`` (positive numbers) at ``phi``.

    A primitive singular at ``phi`` (or within ``h`` of it) is left out.
    Costs ``(2 n + 1)`` rate evaluations per primitive.
    """
    phi = np.asarray(phi, dtype=float)
    n = phi.size
    fields: dict[int, np.ndarray] = {}
    jacobians: dict[int, np.ndarray] = {}
    for i in primitives:
        try:
            f = rollout.joint_rate(phi, i)
            D = np.empty((n, n))
            for k in range(n):
                step = np.zeros(n)
                step[k] = h
                D[:, k] = (rollout.joint_rate(phi + step, i) - rollout.joint_rate(phi - step, i)) / (2 * h)
        except SingularPrimitive:
            continue
        fields[i], jacobians[i] = f, D
    brackets = {
        (i, j): jacobians[j] @ fields[i] - jacobians[i] @ fields[j] for i, j in itertools.combinations(sorted(fields), 2)
    }
    return LocalFields(phi=phi.copy(), fields=fields, brackets=brackets, ee_jacobian=rollout.ee_jacobian(phi))
