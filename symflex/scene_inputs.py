"""The ``inputs`` section of a scene: named control inputs u.

An input is a number a controller sets while the model runs (a joint torque, a motor
voltage scaled to a torque). Joint drives, joint prescriptions, root motions and loads use
input names in their expressions, as they use parameters. Each input has a unit (shown
with it in the C header, the FMU and the summary), a default (a number or an expression
of ``t`` and the parameters, used when nobody drives the input) and optional bounds (a
value given outside them is refused).

The generated CasADi functions take u last, as CasADi's integrators do: ``mass(t, x, p, u)``,
``dae(t, x, z, p, u)``, ``rk4(x, t, h, p, u)``; their C wrappers take it before p:
``<name>_eval_mass(t, x, u, p, M)``. A scene without inputs has u of size 0 and keeps the
signatures of its C wrappers.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from . import expr as ex
from .validate import Reader, SceneError, _show

_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*", re.ASCII)
_UNIT = re.compile(r"[A-Za-z0-9_ ./^*()%-]{0,32}", re.ASCII)
INPUT_KEYS = ("unit", "default", "min", "max", "description")


@dataclass(frozen=True)
class Input:
    """One control input (see docs/scenes.md, ``inputs``)."""

    name: str
    unit: str = ""
    default: ex.Expr = ex.Num(0.0)
    min: float = -math.inf
    max: float = math.inf
    description: str = ""
    default_text: str = "0"      # the default as the scene wrote it

    def to_dict(self) -> dict:
        return {"name": self.name, "unit": self.unit, "min": _finite_or_none(self.min),
                "max": _finite_or_none(self.max), "description": self.description}


def _finite_or_none(v: float):
    return v if math.isfinite(v) else None


def parse_inputs(r: Reader, reserved, param_names) -> tuple:
    """``inputs``: name -> {unit, default, min, max, description} (or a bare number: the default).

    Parameters
    ----------
    r : Reader
        The ``inputs`` mapping.
    reserved : iterable of str
        Names an input may not take (``t``, ``pi``, ``and``, ``or``, the function names).
    param_names : iterable of str
        The scene parameters: an input may not shadow one; defaults may use them.

    Returns
    -------
    tuple of Input
        In the order of the file (the order of u).
    """
    param_names = tuple(param_names)
    out = []
    for k in list(r.data):
        if not (isinstance(k, str) and _NAME.fullmatch(k) and k not in reserved):
            raise SceneError(f"inputs.{k}: input names must be identifiers (ASCII letters, digits, _; starting "
                             f"with a letter) other than t, pi, and, or and the function names, got {_show(k)}")
        if k in param_names:
            raise SceneError(f"inputs.{k}: {k!r} is already a parameter name; inputs and parameters need "
                             "distinct names")
        if not isinstance(r.data[k], dict):
            out.append(Input(k, default=r.expression(k, param_names), default_text=str(r.data[k])))
            continue
        s = r.sub(k)
        unit = s.string("unit", "")
        if not _UNIT.fullmatch(unit):
            raise SceneError(f"inputs.{k}.unit: a unit is up to 32 characters of letters, digits and "
                             f"' ./^*()%-', got {_show(unit)}")
        lo = s.number("min", None)
        hi = s.number("max", None)
        lo, hi = -math.inf if lo is None else lo, math.inf if hi is None else hi
        if not lo < hi:
            raise SceneError(f"inputs.{k}: min must be below max, got min {lo:g}, max {hi:g}")
        default = s.expression("default", param_names, 0.0)
        if isinstance(default, ex.Num) and not lo <= default.value <= hi:
            raise SceneError(f"inputs.{k}.default: must lie within [min, max] = [{lo:g}, {hi:g}], got "
                             f"{default.value:g}")
        desc = s.string("description", "")
        if len(desc) > 200:
            raise SceneError(f"inputs.{k}.description: at most 200 characters, got {len(desc)}")
        s.finish()
        out.append(Input(k, unit, default, lo, hi, desc, str(s.data.get("default", 0))))
    r.finish()
    return tuple(out)


def default_values(inputs, params: dict, t: float) -> list:
    """The inputs' default values at time ``t`` (floats)."""
    return [ex.to_float(i.default, {**params, "t": float(t)}) for i in inputs]


def default_symbols(inputs, symbols: dict) -> dict:
    """Input name -> its default as an expression of the given ``t`` and parameter symbols (SX or MX)."""
    return {i.name: ex.to_casadi(i.default, symbols) for i in inputs}
