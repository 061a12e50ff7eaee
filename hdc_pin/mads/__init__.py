r"""Mixed-variable mesh adaptive direct search (MV-MADS).

This package minimises a blackbox over a *mixed* domain: a point is a pair
``(c, x)`` where ``c`` is a fixed-length tuple of categorical values (any
hashables, compared only for equality) and ``x`` is a vector of ``n`` bounded
continuous variables, ``lower <= x <= upper``.  It is generic (it knows
nothing about robots) and depends only on the standard library and numpy.

Problem
-------
::

    minimise  f(c, x)   subject to   g_j(c, x) <= 0,  lower <= x <= upper.

The blackbox returns ``(f, [g_1, ..., g_m])``.  A point whose ``f`` (or one of
whose ``g_j``) is NaN or infinite is *rejected*: it is cached and counted, but
never becomes an incumbent.

Iteration
---------
Each iteration ``k`` runs, until one of them *succeeds* (see "Success and
mesh update"):

1. the optional user **search** step (candidate points, opportunistic);
2. the **continuous poll** around the poll centres (OrthoMADS directions);
3. the **discrete poll**: the categorical neighbours of the poll centres;
4. the **extended poll** around the promising neighbours (MV-MADS),

then updates the mesh and the barrier threshold.

Mesh and frame (continuous variables)
-------------------------------------
Each continuous variable ``i`` has a scale ``s_i`` (``initial_frame_size``,
default ``(upper_i - lower_i) / 10``).  Sizes are kept *relative* to these
scales through an integer mesh index ``l`` (NOMAD-style frame/mesh pair, not
the granular mesh of NOMAD 4)::

    frame size  Delta = 2^-l                   (poll size)
    mesh size   delta = min(Delta, Delta^2)    (= 4^-l for l >= 0, 2^-l for l < 0)

so that the absolute sizes of variable ``i`` are ``Delta * s_i`` and
``delta * s_i``.  The run starts at ``l = 0`` (frame = scale).  On success
the frame is doubled (``l -= 1``, capped so that the frame never exceeds the
smallest ratio ``(upper_i - lower_i) / s_i``); on failure it is halved
(``l += 1``), which divides the mesh size by 4 -- the classical LTMADS /
OrthoMADS rule.  Powers of two keep the meshes nested and the runs exactly
reproducible.  Variables with ``lower == upper`` are fixed and not polled.

Poll directions (OrthoMADS with random Householder vectors)
-----------------------------------------------------------
At every poll a random vector ``v`` is drawn from the seeded
``numpy.random.Generator`` (instead of the Halton sequence of OrthoMADS) and
the Householder matrix ``H = |v|^2 I - 2 v v^T`` (orthogonal) is formed.
Each column ``h_j`` is scaled so that its largest component equals the
number of mesh steps in a frame, ``Delta / delta`` (``= 2^l`` or 1), and
rounded to integers ``b_j``: the poll points ``x + delta * s * b_j`` lie on
the mesh and on the boundary of the frame ``|x' - x|_inf <= Delta * s``.
The poll set is ``[B, -B]`` (2n directions, a maximal positive basis) or,
with ``n_plus_1=True``, ``[B, -sum_j b_j]`` with the last direction rescaled
and rounded the same way (n+1 directions, a minimal positive basis; if
rounding breaks positive spanning the 2n set is used for that poll).  If
rounding makes ``B`` singular a new ``v`` is drawn (as a last resort the
coordinate basis is used).  The last successful direction, rescaled to the
current frame, is polled first as an extra (n+2-th or 2n+1-th) direction,
and the others follow in decreasing cosine with it.  Poll points are
clipped to the bounds ("snap to bounds"), so points on a bound may leave the
mesh; the cache makes repeated snapped points free.

Discrete and extended poll (MV-MADS, Abramson et al. 2009)
----------------------------------------------------------
The discrete poll evaluates ``(y, x)`` for each categorical neighbour
``y in N(c)`` returned by the user function (the continuous part ``x`` is
carried over).  When neither the continuous nor the discrete poll succeeds,
the *extended poll* examines the evaluated neighbours ``(y, x)`` of the
primary poll centre ``p`` that are "almost as good"::

    f(y, x) < f(p) + xi    and    h(y, x) < h(p) + xi     (xi = extended_poll_trigger)

most promising (lowest ``f``) first.  From each of them a local MADS with
``y`` fixed is run on ``x``, starting at the current mesh index: poll around
the extended centre ``z``; if a poll point is better than ``z`` (feasible
beats infeasible, then lower ``f`` between feasible points, Pareto dominance
in ``(h, f)`` between infeasible ones) move there and double the local
frame, otherwise stop (the extended poll of ``y`` failed).  The extended
poll succeeds as soon as one of its points improves the primary incumbent
(the test of "Success" below).  ``xi = 0`` or ``-inf`` disables the
extended poll (a neighbour with ``f < f(p)`` and ``h < h(p)`` would already
have been a discrete-poll success).  At most ``EXTENDED_POLL_MAX_STEPS``
local moves are made from one neighbour.

Constraints: progressive barrier (Audet & Dennis 2009)
-------------------------------------------------------
Constraint violation is aggregated as ``h(c, x) = sum_j max(g_j, 0)^2``
(``h = 0`` iff feasible).  Infeasible points with ``h <= h_max`` are kept in a
filter of mutually non-dominated points, where ``a`` dominates ``b`` iff
``h(a) <= h(b)``, ``f(a) <= f(b)`` and one inequality is strict; points with
``h > h_max`` are rejected by the barrier.  Two incumbents are kept:

* the feasible incumbent ``F``: the best feasible ``f`` so far;
* the infeasible incumbent ``I``: the filter point with the largest
  ``h <= h_max`` (equivalently, the best ``f`` of the filter).

The primary poll centre is ``F`` if it exists, else ``I``; the secondary
one is ``I`` when both exist.  Both are polled (continuous and discrete,
same directions), primary first.  With respect to the incumbents at the
start of the iteration, the iteration is

* *dominating* if it finds a feasible point better than ``F`` (or a first
  feasible point), or an infeasible point dominating ``I``;
* *improving* if not, but it finds an infeasible point with ``h < h(I)``;
* *unsuccessful* otherwise,

and ``h_max`` is updated as in the paper: ``h_max = h(I)`` after dominating
and unsuccessful iterations, ``h_max = max{h(v) : v in filter, h(v) < h(I)}``
after improving ones (so ``I`` moves to a less infeasible point), starting
from ``h_max = inf``.  An infeasible point found while there is no infeasible
incumbent only seeds the filter.

Success and mesh update
-----------------------
A trial point is a *success* when it improves the **primary** incumbent: a
feasible point with ``f < f(F)`` if ``F`` exists; otherwise a first feasible
point or an infeasible point dominating ``I``.  Successes drive the
opportunistic stops, the step statistics and the mesh:

* success: double the frame;
* no feasible point yet and an improving iteration: keep the frame (paper);
* otherwise: halve the frame.

This departs from the paper in one respect: once a feasible incumbent
exists, progress of the secondary (infeasible) incumbent neither stops the
poll nor keeps or enlarges the frame; it only moves ``I`` and ``h_max``.
Otherwise ``I`` can creep towards the boundary forever (``h -> 0`` in ever
smaller steps) while the frame never shrinks, and opportunistic stops on
``I`` cut the poll around ``F`` short.

Other features
--------------
* Optional user *search* step, called once per iteration before the poll
  and evaluated opportunistically; a successful search skips the poll.
* Opportunistic polling (default): stop at the first success.
* Cache keyed by ``(c, x)`` with ``x`` quantised to ``1e-13`` of each scale:
  no point is evaluated twice; cache hits are not evaluations.
* Exact budget: the blackbox is never called more than ``max_evaluations``
  times.
* ``callback(progress)`` after every blackbox evaluation; returning True stops.
* Stops: ``target_reached`` (feasible ``f <= target_objective``),
  ``max_evaluations``, ``max_iterations``, ``min_frame_size`` (frame below
  ``min_frame_size`` after an unsuccessful iteration, i.e. also no discrete
  or extended poll success; without continuous variables: the first
  unsuccessful iteration), ``stopped`` (callback).

References
----------
* M. A. Abramson, C. Audet, J. W. Chrissis, J. G. Walston, "Mesh adaptive
  direct search algorithms for mixed variable optimization", Optimization
  Letters 3(1):35-47, 2009.
* M. A. Abramson, C. Audet, J. E. Dennis Jr., S. Le Digabel, "OrthoMADS: a
  deterministic MADS instance with orthogonal directions", SIAM J. Optim.
  20(2):948-966, 2009.
* C. Audet, J. E. Dennis Jr., "A progressive barrier for derivative-free
  nonlinear programming", SIAM J. Optim. 20(1):445-472, 2009.
* C. Audet, J. E. Dennis Jr., "Mesh adaptive direct search algorithms for
  constrained optimization", SIAM J. Optim. 17(1):188-217, 2006.
"""

from .solver import minimize
from .types import MadsOptions, MadsProgress, MadsResult, SearchState

__all__ = [
    "MadsOptions",
    "MadsProgress",
    "MadsResult",
    "SearchState",
    "minimize",
]
