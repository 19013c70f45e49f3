"""Tests of the safe scene-file expression parser."""

import dataclasses
import math
import pathlib
import re

import casadi
import numpy as np
import pytest
import sympy

from symflex.expr import (Binary, Call, Compare, ExpressionError, Logic, Name, Num,
                          Unary, free_names, parse, to_casadi, to_float, to_sympy)

PARAMS = ("Ts", "Os", "Omega_s", "a", "b")
SPINUP = "piecewise(t <= Ts, Os/Ts*(t - Ts/(2*pi)*sin(2*pi*t/Ts)), Os)"


def value(text, **values):
    return to_float(parse(text, PARAMS), values)


@pytest.mark.parametrize("text, expected", [
    ("1", 1.0), ("42", 42.0), ("2.5", 2.5), (".5", 0.5), ("1.", 1.0),
    ("1e-3", 0.001), ("2.5E+4", 25000.0), ("3e2", 300.0), (".5e1", 5.0),
    ("1 + 2 * 3", 7.0), ("(1 + 2) * 3", 9.0), ("-2^2", -4.0), ("(-2)^2", 4.0),
    ("2^3^2", 512.0), ("2**3**2", 512.0), ("2 ** 3", 8.0), ("1-2-3", -4.0),
    ("8/2/2", 2.0), ("2^-1", 0.5), ("-3*-2", 6.0), ("+4 - -1", 5.0), ("--2", 2.0),
    ("2*3^2", 18.0), ("-2*3", -6.0), ("10 - 4/2", 8.0), ("2^0.5*2^0.5", 2.0),
    ("pi", math.pi), ("2*pi", 2 * math.pi), ("sin(pi/2)", 1.0), ("cos(0)", 1.0),
    ("tan(pi/4)", 1.0), ("exp(1)", math.e), ("log(exp(2))", 2.0), ("sqrt(16)", 4.0),
    ("abs(-3)", 3.0), ("tanh(0)", 0.0), ("min(3, -1)", -1.0), ("max(3, -1)", 3.0),
    ("max(min(1, 2), 0.5)", 1.0), ("sqrt(3^2 + 4^2)", 5.0),
    (" \t1 +\n 2 ", 3.0),
])
def test_values(text, expected):
    assert value(text) == pytest.approx(expected, rel=1e-14, abs=1e-14)


@pytest.mark.parametrize("t, expected", [(-1.0, 10.0), (0.5, 20.0), (1.0, 20.0),
                                         (2.0, 30.0), (3.0, 40.0)])
def test_piecewise_first_true_wins(t, expected):
    text = "piecewise(t < 0, 10, t <= 1, 20, t < 0.5 or t <= 2, 30, 40)"
    assert value(text, t=t) == expected


@pytest.mark.parametrize("t, expected", [(0.5, 1.0), (0.0, 0.0), (1.0, 0.0), (2.0, 2.0)])
def test_piecewise_logic(t, expected):
    text = "piecewise(t > 0 and t < 1, 1, t >= 2 and (t > 5 or t < 3), 2, 0)"
    assert value(text, t=t) == expected


def test_parameters_and_tree():
    assert value("Omega_s * t + a", Omega_s=2.0, t=3.0, a=1.0) == 7.0
    assert parse("1 + 2") == Binary("+", Num(1.0), Num(2.0))
    assert parse("-t^2", ["t"]) == Unary("-", Binary("^", Name("t"), Num(2.0)))
    assert parse("2**x", ["x"]) == parse("2^x", ["x"])
    tree = parse("piecewise(t<1 and t>0, 1, 2)")
    assert tree == Call("piecewise", (Logic("and", Compare("<", Name("t"), Num(1.0)),
                                            Compare(">", Name("t"), Num(0.0))),
                                      Num(1.0), Num(2.0)))
    with pytest.raises(dataclasses.FrozenInstanceError):
        tree.func = "sin"


def test_yaml_numbers():
    assert parse(3) == Num(3.0)
    assert parse(-2.5) == Num(-2.5)
    assert to_float(parse(np.float64(1.5)), {}) == 1.5
    for bad in (True, None, [1], float("nan"), float("inf"), 10**400):
        with pytest.raises(ExpressionError):
            parse(bad)


def test_free_names():
    assert free_names(parse(SPINUP, PARAMS)) == {"t", "Ts", "Os"}
    assert free_names(parse("2*pi")) == frozenset()
    assert free_names(parse("piecewise(a < b, 1, t)", PARAMS)) == {"a", "b", "t"}


def test_sympy_structure():
    t, Ts, Os = sympy.symbols("t Ts Os")
    syms = {"t": t, "Ts": Ts, "Os": Os}
    expr = to_sympy(parse(SPINUP, PARAMS), syms)
    assert isinstance(expr, sympy.Piecewise)
    assert expr.has(sympy.pi)
    assert expr.args[0].cond.canonical == (t <= Ts).canonical and expr.args[1] == (Os, True)
    assert to_sympy(parse("1/2"), {}) == sympy.Rational(1, 2)
    assert to_sympy(parse("min(t, 1) + max(t, 2)"), syms) == sympy.Min(t, 1) + sympy.Max(t, 2)
    assert to_sympy(parse("abs(t)"), syms) == sympy.Abs(t)
    assert to_sympy(parse("t^2"), syms) == t**2


CROSS_CHECK = [
    SPINUP,
    "piecewise(t < Ts/2 and t > 0.1, sin(t)^2, t > Ts or t < 0.05, -t, Os*exp(-t))",
    "min(t, Ts) - max(Os, t^2) + abs(t - Ts) + tanh(Os*t) + cos(t)/sqrt(1 + t)",
    "log(1 + t) * tan(t/10) - 2^-t + Os**(1/2) - -t",
]


@pytest.mark.parametrize("text", CROSS_CHECK)
def test_backends_agree(text):
    tree = parse(text, PARAMS)
    t, Ts, Os = sympy.symbols("t Ts Os", real=True)
    sym = to_sympy(tree, {"t": t, "Ts": Ts, "Os": Os})
    ct, cTs, cOs = (casadi.SX.sym(n) for n in ("t", "Ts", "Os"))
    fun = casadi.Function("f", [ct, cTs, cOs], [to_casadi(tree, {"t": ct, "Ts": cTs, "Os": cOs})])
    rng = np.random.default_rng(1234)
    for _ in range(50):
        ts, os_ = rng.uniform(0.5, 3.0), rng.uniform(1.0, 10.0)
        tv = rng.uniform(0.0, 2 * ts)
        ref = to_float(tree, {"t": tv, "Ts": ts, "Os": os_})
        assert float(sym.subs({t: tv, Ts: ts, Os: os_})) == pytest.approx(ref, rel=1e-12)
        assert float(fun(tv, ts, os_)) == pytest.approx(ref, rel=1e-12)
        # CasADi also accepts plain floats
        assert float(to_casadi(tree, {"t": tv, "Ts": ts, "Os": os_})) == pytest.approx(ref)


def test_spinup_values():
    tree = parse(SPINUP, PARAMS)
    assert to_float(tree, {"t": 0.0, "Ts": 2.0, "Os": 5.0}) == 0.0
    assert to_float(tree, {"t": 1.0, "Ts": 2.0, "Os": 5.0}) == pytest.approx(2.5)
    assert to_float(tree, {"t": 2.0, "Ts": 2.0, "Os": 5.0}) == pytest.approx(5.0)
    assert to_float(tree, {"t": 7.0, "Ts": 2.0, "Os": 5.0}) == 5.0


@pytest.mark.parametrize("text, message", [
    ("__import__('os')", r"unknown name '__import__' at position 0; allowed names: t, pi, Ts"),
    ("os.system", r"unknown name 'os' at position 0"),
    ("t.real", r"unexpected character '\.' at position 1"),
    ("lambda", r"unknown name 'lambda' at position 0"),
    ("lambda: 1", r"unknown name 'lambda' at position 0"),
    ("[1]", r"unexpected character '\[' at position 0"),
    ('"str"', r"""unexpected character '"' at position 0"""),
    ("'str'", r"""unexpected character "'" at position 0"""),
    ("1 +", r"unexpected end of expression at position 3; expected a number"),
    ("", r"unexpected end of expression at position 0"),
    ("(1 + 2", r"unexpected end of expression at position 6; expected an operator or '\)'"),
    ("1 + 2)", r"unexpected '\)' at position 5; expected an operator or end"),
    ("2 3", r"unexpected '3' at position 2"),
    ("sin(1,2)", r"function 'sin' at position 0 takes 1 argument, got 2"),
    ("max(1)", r"function 'max' at position 0 takes 2 arguments, got 1"),
    ("cos()", r"function 'cos' at position 0 takes 1 argument, got 0"),
    ("min(1,)", r"unexpected '\)' at position 6"),
    ("sin", r"function 'sin' at position 0 must be called"),
    ("foo(1)", r"unknown function 'foo' at position 0; allowed functions: sin, cos"),
    ("Ts(1)", r"'Ts' at position 0 is not a function"),
    ("x + 1", r"unknown name 'x' at position 0; allowed names: t, pi, Ts, Os"),
    ("1 + Sin(t)", r"unknown function 'Sin' at position 4"),
    ("piecewise(1,2)", r"piecewise at position 0 takes an odd number \(>= 3\).*got 2"),
    ("piecewise(t<1,2,3,4)", r"piecewise .*got 4"),
    ("piecewise(t, 1, 2)", r"piecewise argument 1 at position 10 must be a condition"),
    ("piecewise(t<1, t<2, 3)", r"condition '<' at position 16 is only allowed as a piecewise"),
    ("t < 1", r"condition '<' at position 2 is only allowed as a piecewise condition"),
    ("(t >= 1) * 2", r"condition '>=' at position 3 is only allowed"),
    ("sin(t < 1)", r"condition '<' at position 6"),
    ("piecewise(0 < t < 1, 1, 2)", r"chained comparison at position 16"),
    ("piecewise(t < 1 and 2, 1, 2)", r"operand of 'and' at position 20 must be a comparison"),
    ("1 and 2", r"operand of 'and' at position 0"),
    ("t or", r"unexpected end of expression"),
    ("t = 1", r"unexpected character '=' at position 2"),
    ("t == 1", r"unexpected character '='"),
    ("1e999", r"number '1e999' at position 0 is out of range"),
    ("2.5.3", r"unexpected '\.3' at position 3"),
    ("t; 1", r"unexpected character ';' at position 1"),
    ("x" * 5000, r"expression too long \(5000 characters, maximum 2000\)"),
    ("(" * 200 + "1" + ")" * 200,
     r"expression nested too deeply at position \d+ \(maximum depth 100\)"),
    ("-" * 500 + "1", r"nested too deeply"),
    ("2^" * 300 + "2", r"nested too deeply"),
    ("2^" * 999 + "2", r"nested too deeply"),
    ("sin(" * 300 + "1" + ")" * 300, r"nested too deeply"),
    ("(-" * 999, r"nested too deeply"),
    ("1" * 2000, r"number '1{20}' at position 0 is out of range"),
    ("+".join(["1"] * 300), r"nested too deeply"),
])
def test_rejections(text, message):
    with pytest.raises(ExpressionError, match=message) as info:
        parse(text, PARAMS)
    assert "\n" not in str(info.value) and len(str(info.value)) < 200


def test_error_is_value_error():
    assert issubclass(ExpressionError, ValueError)


def test_limits_accept_moderate_nesting():
    assert value("(" * 90 + "1" + ")" * 90) == 1.0
    assert value("+".join(["1"] * 90)) == 90.0
    assert value("1 + " + "0" * 1990) == 1.0  # 1994 characters


@pytest.mark.parametrize("names", [["_x"], ["sin"], ["and"], ["pi"], ["1a"], ["a.b"], [3]])
def test_invalid_parameter_names(names):
    with pytest.raises(ExpressionError, match="invalid parameter name"):
        parse("1", names)


def test_evaluation_errors():
    with pytest.raises(ExpressionError, match="no value given for name 'Ts'"):
        to_float(parse("Ts", PARAMS), {})
    with pytest.raises(ExpressionError, match="no value given for name 't'"):
        to_sympy(parse("t"), {})
    for text in ("log(-1)", "1/0", "sqrt(-1)", "(-8)^(1/3)", "exp(1000)"):
        with pytest.raises(ExpressionError, match="cannot evaluate"):
            value(text)
    # only the selected piecewise branch is evaluated numerically
    assert value("piecewise(t > 0, log(t), 0)", t=0.0) == 0.0


def test_no_dynamic_evaluation_in_source():
    source = pathlib.Path(__file__).parents[1].joinpath("symflex", "expr.py").read_text()
    for pattern in (r"\beval\(", r"\bexec\(", r"sympify\(", r"parse_expr", r"literal_eval",
                    r"^\s*import ast", r"^\s*from ast", r"__import__\(", r"compile\("):
        assert not re.search(pattern, source.replace("re.compile(", ""), re.M), pattern
