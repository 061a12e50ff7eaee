"""Reactionless trajectory optimisation (direct collocation with CasADi and IPOPT).

Modules, one concept each:

- :mod:`.symbolic`: CasADi chain of the floating arm, ``r(phi) = p_ee - c`` and ``H_bm(phi)``.
- :mod:`.collocation`: the optimiser (joint knots, reactionless at every collocation point).
- :mod:`.realise`: an exactly reactionless continuous path from the optimiser's, its
  end-effector correction and the independently integrated attitude deviation.
- :mod:`.decompose`: a reactionless rate as an L1-cheapest sum of primitive null vectors.

Only the stable low-level modules are imported (model, momentum, collision, exceptions).
"""
