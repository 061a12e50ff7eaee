"""An IPOPT iteration callback that stops a solve at a wall-clock deadline.

IPOPT's own ``max_wall_time`` is fixed when CasADi builds the solver, but the
planner's time limit (``planner.max_time``) leaves a different time to every
solve. CasADi calls ``iteration_callback`` after each IPOPT iteration with the
iterate (``x``, ``f``, ``g`` and the multipliers); a nonzero return stops the
solve with status ``User_Requested_Stop``, keeping that iterate.
"""

from __future__ import annotations

import time

import casadi as ca


class DeadlineStop(ca.Callback):
    """Stops the solve it is given to once ``time.perf_counter()`` passes :attr:`deadline` (None: never).

    Args:
        nx, ng, np_: The NLP's numbers of variables, constraints and parameters (the callback's
            input sparsities: those of ``nlpsol``'s outputs).
    """

    def __init__(self, nx: int, ng: int, np_: int) -> None:
        ca.Callback.__init__(self)
        self._sizes = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "lam_p": np_, "f": 1}
        self.deadline: float | None = None
        self.construct("deadline_stop", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._sizes[ca.nlpsol_out(i)])

    def eval(self, arg):
        return [int(self.deadline is not None and time.perf_counter() > self.deadline)]
