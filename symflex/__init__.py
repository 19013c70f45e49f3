"""symflex: flexible multibody dynamics in the floating frame of reference.

Scene -> invariants -> sympy equations per frame -> CasADi C -> IDAS.
"""

__version__ = "0.1.0"
