"""Safe whitelist expression parser for scene files (written by untrusted users).

A hand-written tokenizer and precedence-climbing parser (never ``eval``,
``sympify`` or ``ast``) reads numbers, ``t``, ``pi``, parameter names,
``+ - * /``, ``^`` or ``**`` (right-associative), unary ``+ -``, parentheses,
the ``FUNCTIONS`` and, as ``piecewise`` conditions only, comparisons
``< <= > >=`` joined by ``and``/``or``, e.g.
``piecewise(t <= Ts, Os/Ts*(t - Ts/(2*pi)*sin(2*pi*t/Ts)), Os)``.
"""

from __future__ import annotations

import math
import numbers
import operator
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple, Union

import casadi

if TYPE_CHECKING:
    import sympy

MAX_LENGTH = 2000
MAX_DEPTH = 100
#: Allowed functions and their number of arguments (None: piecewise rule).
FUNCTIONS = {"sin": 1, "cos": 1, "tan": 1, "exp": 1, "log": 1, "sqrt": 1,
             "abs": 1, "tanh": 1, "min": 2, "max": 2, "piecewise": None}


class ExpressionError(ValueError):
    """An expression is malformed, uses a forbidden name or exceeds a limit."""


@dataclass(frozen=True)
class Num:
    """A number literal."""
    value: float


@dataclass(frozen=True)
class Name:
    """A name: ``t``, ``pi`` or a scene parameter."""
    name: str


@dataclass(frozen=True)
class Unary:
    """Unary ``+`` or ``-`` applied to ``arg``."""
    op: str
    arg: "Expr"


@dataclass(frozen=True)
class Binary:
    """Arithmetic ``left op right`` with op one of ``+ - * / ^``."""
    op: str
    left: "Expr"
    right: "Expr"


@dataclass(frozen=True)
class Call:
    """Call of a whitelisted function."""
    func: str
    args: tuple


@dataclass(frozen=True)
class Compare:
    """Comparison ``left op right`` with op one of ``< <= > >=``."""
    op: str
    left: "Expr"
    right: "Expr"


@dataclass(frozen=True)
class Logic:
    """Conditions combined with ``and`` or ``or``."""
    op: str
    left: "Expr"
    right: "Expr"


Expr = Union[Num, Name, Unary, Binary, Call, Compare, Logic]

_TOKEN = re.compile(r"(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
                    r"|(?P<name>[A-Za-z_][A-Za-z0-9_]*)"
                    r"|(?P<op>\*\*|<=|>=|[-+*/^<>(),])", re.ASCII)
_IDENT = re.compile(r"[A-Za-z][A-Za-z0-9_]*", re.ASCII)
_PREC = {"or": 1, "and": 2, "<": 3, "<=": 3, ">": 3, ">=": 3,
         "+": 4, "-": 4, "*": 5, "/": 5, "^": 7, "**": 7}
_UNARY_PREC = 6  # binds looser than ^ (so -2^2 == -4), tighter than * /
_COMPARE = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge}
_ARITH = {"+": operator.add, "-": operator.sub, "*": operator.mul, "/": operator.truediv}


class _Tok(NamedTuple):
    kind: str  # num, name, op, bad, end
    value: str
    pos: int


class _Item(NamedTuple):
    node: Expr
    pos: int  # operator position for conditions, start position otherwise
    depth: int
    cond: bool


def _tokenize(text):
    tokens, pos = [], 0
    while True:
        while pos < len(text) and text[pos] in " \t\r\n":
            pos += 1
        if pos == len(text):
            return tokens + [_Tok("end", "", pos)]
        m = _TOKEN.match(text, pos)
        if m is None:  # reported only if the parser gets this far
            return tokens + [_Tok("bad", text[pos], pos)]
        word = m.group()
        tokens.append(_Tok("op" if word in ("and", "or") else m.lastgroup, word, pos))
        pos = m.end()


class _Parser:
    """Precedence climbing; op tokens are recognised by value alone (no other
    token kind can have the value of an operator)."""

    def __init__(self, text, names):
        self.toks, self.i, self.nest, self.names = _tokenize(text), 0, 0, names

    def next(self):
        self.i += 1
        return self.toks[self.i - 1]

    def fail(self, tok, expected):
        what = {"end": "end of expression", "bad": f"character {tok.value!r}"}
        raise ExpressionError(f"unexpected {what.get(tok.kind, repr(tok.value))} at "
                              f"position {tok.pos}; expected {expected}")

    def make(self, node, pos, children, cond=False):
        depth = 1 + max((c.depth for c in children), default=0)
        if depth > MAX_DEPTH or self.nest > MAX_DEPTH:
            raise ExpressionError(f"expression nested too deeply at position {pos} "
                                  f"(maximum depth {MAX_DEPTH})")
        return _Item(node, pos, depth, cond)

    def value(self, *items):
        for item in items:
            if item.cond:
                raise ExpressionError(f"condition {item.node.op!r} at position "
                                      f"{item.pos} is only allowed as a piecewise condition")
        return items[0]

    def parse(self):
        item = self.value(self.binary(0))
        if self.toks[self.i].kind != "end":
            self.fail(self.toks[self.i], "an operator or end of expression")
        return item.node

    def binary(self, min_prec):
        self.nest += 1  # every recursion passes here
        self.make(None, self.toks[self.i].pos, ())
        left = self.unary()
        while _PREC.get((tok := self.toks[self.i]).value, -1) >= min_prec:
            self.next()
            prec, op = _PREC[tok.value], "^" if tok.value == "**" else tok.value
            right = self.binary(prec if op == "^" else prec + 1)
            if op in ("and", "or"):
                for side in (left, right):
                    if not side.cond:
                        raise ExpressionError(f"operand of {op!r} at position {side.pos}"
                                              " must be a comparison such as t < 1")
                left = self.make(Logic(op, left.node, right.node), tok.pos,
                                 (left, right), True)
            elif op in _COMPARE:
                if isinstance(left.node, Compare):
                    raise ExpressionError(f"chained comparison at position {tok.pos}; "
                                          "use 'and', e.g. 0 < t and t < 1")
                self.value(left, right)
                left = self.make(Compare(op, left.node, right.node), tok.pos,
                                 (left, right), True)
            else:
                self.value(left, right)
                left = self.make(Binary(op, left.node, right.node), left.pos, (left, right))
        self.nest -= 1
        return left

    def unary(self):
        tok = self.toks[self.i]
        if tok.value in ("+", "-"):
            self.next()
            arg = self.value(self.binary(_UNARY_PREC))
            return self.make(Unary(tok.value, arg.node), tok.pos, (arg,))
        return self.atom()

    def atom(self):
        tok = self.next()
        name, called = tok.value, tok.kind == "name" and self.toks[self.i].value == "("
        if tok.kind == "num":
            if not math.isfinite(value := float(name)):
                raise ExpressionError(f"number {name[:20]!r} at position {tok.pos} "
                                      "is out of range")
            return self.make(Num(value), tok.pos, ())
        if tok.kind == "name":
            if name.startswith("_") or not (name in self.names or name in FUNCTIONS):
                what = "function" if called and not name.startswith("_") else "name"
                allowed = ", ".join(FUNCTIONS if what == "function" else self.names)
                raise ExpressionError(f"unknown {what} {name!r} at position {tok.pos}; "
                                      f"allowed {what}s: {allowed}")
            if name in FUNCTIONS and called:
                return self.call(tok)
            if name in FUNCTIONS:
                raise ExpressionError(f"function {name!r} at position {tok.pos} must "
                                      f"be called with arguments, e.g. {name}(t)")
            if called:
                raise ExpressionError(f"{name!r} at position {tok.pos} is not a function")
            return self.make(Name(name), tok.pos, ())
        if name != "(":
            self.fail(tok, "a number, name, function call or '('")
        inner = self.binary(0)
        if (close := self.next()).value != ")":
            self.fail(close, "an operator or ')'")
        return inner if inner.cond else inner._replace(pos=tok.pos)

    def call(self, tok):
        name, args = tok.value, []
        self.next()  # '('
        while self.toks[self.i].value != ")" or args:
            args.append(self.binary(0))
            if (sep := self.next()).value == ")":
                break
            if sep.value != ",":
                self.fail(sep, "',' or ')'")
        else:
            self.next()  # ')' of an empty argument list
        arity, n = FUNCTIONS[name], len(args)
        if arity is None and (n < 3 or n % 2 == 0):
            raise ExpressionError(f"piecewise at position {tok.pos} takes an odd number"
                                  f" (>= 3) of arguments (cond1, value1, ..., default),"
                                  f" got {n}")
        if arity is not None and n != arity:
            raise ExpressionError(f"function {name!r} at position {tok.pos} takes "
                                  f"{arity} argument{'s' * (arity > 1)}, got {n}")
        for k, arg in enumerate(args[:-1:2] if arity is None else ()):
            if not arg.cond:
                raise ExpressionError(f"piecewise argument {2 * k + 1} at position "
                                      f"{arg.pos} must be a condition such as t < 1")
        self.value(*(args[1::2] + args[-1:] if arity is None else args))
        return self.make(Call(name, tuple(a.node for a in args)), tok.pos, args)


def parse(text: str | int | float, names: Iterable[str] = ()) -> Expr:
    """Parse an expression of a scene file.

    Parameters
    ----------
    text : str or int or float
        Expression text, or a plain (non-bool) number as read from YAML.
    names : iterable of str
        Allowed parameter names besides ``t`` and ``pi``.

    Returns
    -------
    Expr
        The syntax tree.

    Raises
    ------
    ExpressionError
        On syntax errors, unknown names or functions, misplaced conditions,
        text longer than ``MAX_LENGTH`` or nesting deeper than ``MAX_DEPTH``.
    """
    allowed = dict.fromkeys(["t", "pi"])
    for name in names:
        if not (isinstance(name, str) and _IDENT.fullmatch(name)) or name in FUNCTIONS \
                or name in ("and", "or", "pi"):
            raise ExpressionError(f"invalid parameter name {name!r}")
        allowed[name] = None
    if isinstance(text, numbers.Real) and not isinstance(text, bool):
        try:
            value = float(text)
        except OverflowError:
            value = math.inf
        if not math.isfinite(value):
            raise ExpressionError(f"number {value} is not finite")
        return Num(value)
    if not isinstance(text, str):
        raise ExpressionError("expected an expression string or a number, "
                              f"got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"expression too long ({len(text)} characters, "
                              f"maximum {MAX_LENGTH})")
    return _Parser(text, list(allowed)).parse()


def free_names(expr: Expr) -> frozenset[str]:
    """Names (``t`` and parameters, not the constant ``pi``) used by ``expr``."""
    found, stack = set(), [expr]
    while stack:
        node = stack.pop()
        if isinstance(node, Name):
            found.add(node.name)
        elif isinstance(node, Unary):
            stack.append(node.arg)
        elif isinstance(node, Call):
            stack.extend(node.args)
        elif not isinstance(node, Num):
            stack.extend((node.left, node.right))
    return frozenset(found - {"pi"})


def _pairs(args):
    return list(zip(args[:-1:2], args[1::2]))


def _funcs(module, abs_, min_, max_):
    names = ("sin", "cos", "tan", "exp", "log", "sqrt", "tanh")
    return {**{f: getattr(module, f) for f in names}, "abs": abs_, "min": min_, "max": max_}


def _evaluate(expr, values, num, pi, funcs, logic, piecewise, power):
    def ev(e):
        if isinstance(e, Num):
            return num(e.value)
        if isinstance(e, Name):
            if e.name == "pi":
                return pi
            if e.name not in values:
                raise ExpressionError(f"no value given for name {e.name!r}")
            return values[e.name]
        if isinstance(e, Unary):
            return -ev(e.arg) if e.op == "-" else ev(e.arg)
        if isinstance(e, Binary):
            return (power if e.op == "^" else _ARITH[e.op])(ev(e.left), ev(e.right))
        if isinstance(e, Compare):
            return _COMPARE[e.op](ev(e.left), ev(e.right))
        if isinstance(e, Logic):
            return logic[e.op](ev(e.left), ev(e.right))
        if isinstance(e, Call):
            if e.func == "piecewise":
                return piecewise(ev, e.args)
            return funcs[e.func](*map(ev, e.args))
        raise TypeError(f"not an expression node: {e!r}")
    return ev(expr)


def to_sympy(expr: Expr, symbols: Mapping[str, sympy.Basic]) -> sympy.Expr:
    """Convert an expression to sympy.

    Parameters
    ----------
    expr : Expr
        Tree from :func:`parse`.
    symbols : mapping of str to sympy.Basic
        Values of ``t`` and the parameters; ``pi`` is ``sympy.pi``.

    Returns
    -------
    sympy.Expr
        Integer literals become ``sympy.Integer``, others ``sympy.Float``;
        ``piecewise`` becomes ``sympy.Piecewise``.
    """
    import sympy

    def piecewise(ev, args):
        pairs = [(ev(v), ev(c)) for c, v in _pairs(args)]
        return sympy.Piecewise(*pairs, (ev(args[-1]), True))

    def num(v):
        return sympy.Integer(int(v)) if v.is_integer() else sympy.Float(v)

    return _evaluate(expr, symbols, num, sympy.pi,
                     _funcs(sympy, sympy.Abs, sympy.Min, sympy.Max),
                     {"and": sympy.And, "or": sympy.Or}, piecewise, operator.pow)


def to_casadi(expr: Expr, symbols: Mapping[str, casadi.SX | casadi.MX | float]):
    """Convert an expression to CasADi.

    Parameters
    ----------
    expr : Expr
        Tree from :func:`parse`.
    symbols : mapping of str to casadi.SX, casadi.MX or float
        Values of ``t`` and the parameters; ``pi`` is ``math.pi``.

    Returns
    -------
    casadi.SX or casadi.MX or float
        ``piecewise`` becomes nested ``casadi.if_else`` (all branches are
        evaluated), ``and``/``or`` become ``logic_and``/``logic_or``.
    """
    def piecewise(ev, args):
        result = ev(args[-1])
        for cond, val in reversed(_pairs(args)):
            result = casadi.if_else(ev(cond), ev(val), result)
        return result

    return _evaluate(expr, symbols, float, math.pi,
                     _funcs(casadi, casadi.fabs, casadi.fmin, casadi.fmax),
                     {"and": casadi.logic_and, "or": casadi.logic_or},
                     piecewise, casadi.power)


def to_float(expr: Expr, values: Mapping[str, float]) -> float:
    """Evaluate an expression with the ``math`` module.

    Parameters
    ----------
    expr : Expr
        Tree from :func:`parse`.
    values : mapping of str to float
        Values of ``t`` and the parameters.

    Returns
    -------
    float
        The value; only the selected ``piecewise`` branch is evaluated.

    Raises
    ------
    ExpressionError
        On a missing value, a domain error, division by zero or overflow.
    """
    def piecewise(ev, args):
        for cond, val in _pairs(args):
            if ev(cond):
                return ev(val)
        return ev(args[-1])

    logic = {"and": lambda a, b: a and b, "or": lambda a, b: a or b}
    try:
        return float(_evaluate(expr, values, float, math.pi,
                               _funcs(math, math.fabs, min, max), logic,
                               piecewise, math.pow))
    except ExpressionError:
        raise
    except (ArithmeticError, ValueError) as exc:
        raise ExpressionError(f"cannot evaluate expression: {exc}") from None
