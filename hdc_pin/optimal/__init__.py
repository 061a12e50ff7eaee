"""Reactionless trajectory optimisation (direct collocation with CasADi and IPOPT).

Modules, one concept each:

- :mod:`.symbolic`: CasADi chain of the floating arm, ``r(phi) = p_ee - c`` and ``H_bm(phi)``.
- :mod:`.basis`: Lagrange polynomials and Gauss-Legendre points of one interval.
- :mod:`.ik`: damped least-squares IK of ``r`` (initial guesses).
- :mod:`.collocation`: the optimiser (joint knots, reactionless at every collocation point).
- :mod:`.hermite`: the Hermite-Simpson optimiser the planner's optimal stage uses (knots and
  rates, reactionless at the knots and the cubics' middles; :mod:`hdc_pin.search.optimal`).
- :mod:`.clearance`: collision clearance as smooth constraints (spheres on the arm, boxes on
  the bus), for :mod:`.hermite` (``planner.optimal_clearance``, off by default).
- :mod:`.flow`: the projected (exactly reactionless) flow as compiled CasADi RK4 and its Jacobian.
- :mod:`.realise`: an exactly reactionless continuous path closed from the optimiser's
  (multiple-shooting Gauss-Newton, end effector on the goal) and the independently
  integrated attitude deviation.
- :mod:`.decompose`: a reactionless rate as an L1-cheapest sum of primitive null vectors.
- :mod:`.manoeuvre`: the reverse problem, a joint loop whose zero-momentum holonomy turns the
  base by a commanded rotation (attitude manoeuvres; :mod:`hdc_pin.search.manoeuvre`).

Only the stable low-level modules are imported (model, momentum, collision, exceptions).

Not here: collision avoidance in the NLP. The paths are measured against the
real :class:`~hdc_pin.collision.CollisionChecker` afterwards (``scripts/optimal_sweep.py``,
column ``clear``); long UR5 paths come within -0.11 m (penetration) of the bus or
the arm. A 3-spheres-per-link cover with a superellipsoid bus, constrained at
every second knot, was tried and did not converge (IPOPT iteration limit on the
UR5 20 cm goals, start already inside the conservative cover by 2 cm).
"""
