"""Lower sympy expressions to CasADi SX, sharing every repeated subtree."""

from __future__ import annotations

import math
from typing import Mapping

import casadi as ca
import sympy as sp

_FUNCS = {
    sp.sin: ca.sin, sp.cos: ca.cos, sp.tan: ca.tan, sp.exp: ca.exp, sp.log: ca.log,
    sp.tanh: ca.tanh, sp.Abs: ca.fabs, sp.sinh: ca.sinh, sp.cosh: ca.cosh,
}


class Lowering:
    """Converts sympy trees to SX with a memo, so shared subtrees are built once."""

    def __init__(self, env: Mapping[sp.Symbol, object]):
        self.memo: dict = dict(env)

    def __call__(self, e):
        if isinstance(e, sp.MatrixBase):
            return ca.vertcat(*[ca.horzcat(*[self(e[i, j]) for j in range(e.shape[1])])
                                for i in range(e.shape[0])]) if e.shape[0] and e.shape[1] else ca.SX(*e.shape)
        # only expressions built by symflex itself come here (never scene text): no parsing involved
        if not isinstance(e, sp.Basic):
            e = sp.Integer(e) if isinstance(e, int) else sp.Float(e)
        return self._lower(e)

    def _lower(self, e):
        hit = self.memo.get(e)
        if hit is not None:
            return hit
        if e.is_Number:
            out = ca.SX(float(e))
        elif e.is_Symbol:
            raise KeyError(f"symbol {e} has no value in the lowering environment")
        elif e.is_Add:
            args = [self._lower(a) for a in e.args]
            out = args[0]
            for a in args[1:]:
                out = out + a
        elif e.is_Mul:
            coeff = 1.0
            factors = []
            for a in e.args:
                if a.is_Number:
                    coeff *= float(a)
                else:
                    factors.append(a)
            # sympy orders the factors (invariant symbols, upper case, before the states): the product of all
            # but the first is itself memoized, so a monomial in the states is built once for all its terms
            if len(factors) > 2:
                rest = [self._lower(factors[0]), self._lower(sp.Mul(*factors[1:], evaluate=False))]
            else:
                rest = [self._lower(a) for a in factors]
            out = rest[0] if rest else ca.SX(coeff)
            for a in rest[1:]:
                out = out * a
            if rest and coeff == -1.0:
                out = -out
            elif rest and coeff != 1.0:
                out = coeff * out
        elif e.is_Pow:
            base = self._lower(e.base)
            ex = e.exp
            if ex.is_Integer and 0 < int(ex) <= 8:
                out = base
                for _ in range(int(ex) - 1):
                    out = out * base
            elif ex == sp.Rational(1, 2):
                out = ca.sqrt(base)
            elif ex == -1:
                out = 1.0 / base
            else:
                out = base ** self._lower(ex)
        elif e.func in _FUNCS:
            out = _FUNCS[e.func](self._lower(e.args[0]))
        elif e == sp.pi:
            out = ca.SX(math.pi)
        else:
            raise TypeError(f"cannot lower {type(e).__name__}: {e}")
        self.memo[e] = out
        return out
