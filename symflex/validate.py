"""A small reader for untrusted nested data: every error names its key path.

Usage::

    r = Reader(data, "")            # the whole document
    body = r.sub("bodies").item(0)  # -> path "bodies[0]"
    L = body.sub("beam").number("length", min_exclusive=0)
    r.finish()                      # unknown keys are errors
"""

from __future__ import annotations

import math
import re
from typing import Any, Iterable

from . import expr as ex


class SceneError(ValueError):
    """A scene file is invalid; the message names the key path, the value and what is expected."""


def _show(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


class Reader:
    """Typed access to a mapping, recording which keys were read."""

    def __init__(self, data: Any, path: str = "", expected: str = "a mapping"):
        if not isinstance(data, dict):
            raise SceneError(f"{path or '<scene>'}: must be {expected}, got {_show(data)}")
        self.data = data
        self.path = path
        self.used: set[str] = set()
        self.known: set[str] = set()     # valid keys that may not have been read (declare)
        self.children: list[Reader] = []

    def _p(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def has(self, key: str) -> bool:
        return key in self.data

    def declare(self, keys: Iterable[str]) -> None:
        """Name ``keys`` as valid here even if the parser returns before reading them: :meth:`finish`
        lists them among the expected keys (a key given but not read stays an error)."""
        self.known.update(keys)

    def raw(self, key: str, default: Any = ..., required: bool = False) -> Any:
        self.used.add(key)
        if key not in self.data or self.data[key] is None and default is not ...:
            if required or default is ...:
                import difflib
                # a required key misspelt: name the typo rather than the missing key (only where the
                # valid keys are declared: elsewhere a close key may be valid but not read yet)
                typo = difflib.get_close_matches(key, [str(k) for k in self.data if k not in self.known], n=1) \
                    if self.known else []
                if typo:
                    raise SceneError(f"{self._p(typo[0])}: unknown key {typo[0]!r}; did you mean {key!r}? "
                                     f"({key} is required)")
                raise SceneError(f"{self._p(key)}: missing (required)")
            return default
        return self.data[key]

    def error(self, key: str, msg: str) -> SceneError:
        return SceneError(f"{self._p(key)}: {msg}")

    # -- scalars -----------------------------------------------------------
    def number(self, key: str, default: Any = ..., *, min: float | None = None, min_exclusive: float | None = None,
               max: float | None = None, integer: bool = False) -> float:
        v = self.raw(key, default)
        if v is None and default is None:
            return None
        return check_number(v, self._p(key), min=min, min_exclusive=min_exclusive, max=max, integer=integer)

    def boolean(self, key: str, default: Any = ...) -> bool:
        v = self.raw(key, default)
        if not isinstance(v, bool):
            raise self.error(key, f"must be true or false, got {_show(v)}")
        return v

    def string(self, key: str, default: Any = ..., *, choices: Iterable[str] | None = None,
               identifier: bool = False) -> str:
        v = self.raw(key, default)
        if v is None and default is None:
            return None
        if not isinstance(v, str):
            raise self.error(key, f"must be a string, got {_show(v)}")
        if choices is not None and v not in tuple(choices):
            raise self.error(key, f"must be one of {', '.join(choices)}, got {_show(v)}")
        if identifier and not (v.isidentifier() and v.isascii() and not v.startswith("_")):
            raise self.error(key, f"must be an identifier (letters, digits, _; not starting with _ or a digit), got {_show(v)}")
        return v

    def expression(self, key: str, names: Iterable[str], default: Any = ...):
        v = self.raw(key, default)
        return check_expression(v, self._p(key), names)

    def expressions(self, key: str, names: Iterable[str], default: Any = ..., *, length: int | None = None) -> tuple:
        """A list of expressions (numbers or expression strings), each checked with its index in the path.

        Parameters
        ----------
        key : str
            The key.
        names : iterable of str
            Names the expressions may use besides ``t`` and ``pi``.
        default : list, optional
            Used when the key is absent (required if not given).
        length : int, optional
            Required number of entries.

        Returns
        -------
        tuple
            The parsed expressions.
        """
        v = self.seq(key, default, length=length)
        return tuple(check_expression(x, f"{self._p(key)}[{i}]", names) for i, x in enumerate(v))

    def direction(self, key: str, default: Any = ...) -> tuple[list[float], float]:
        """A nonzero 3-vector (an axis) and its norm.

        Parameters
        ----------
        key : str
            The key.
        default : list, optional
            Used when the key is absent (required if not given).

        Returns
        -------
        vector : list of float
            As given (not normalised).
        norm : float
            Its Euclidean norm, > 0.
        """
        v = self.vector(key, default)
        norm = math.sqrt(sum(a * a for a in v))
        if norm == 0:
            raise self.error(key, f"must be a nonzero vector, got {v}")
        return v, norm

    def quaternion(self, key: str, default: Any = ...) -> tuple[list[float], float]:
        """A unit quaternion ``[w, x, y, z]`` (norm 1 to 1e-6) and its norm.

        Parameters
        ----------
        key : str
            The key.
        default : list, optional
            Used when the key is absent (required if not given).

        Returns
        -------
        quaternion : list of float
            As given (not renormalised).
        norm : float
            Its Euclidean norm.
        """
        q = self.vector(key, default, length=4)
        norm = math.sqrt(sum(a * a for a in q))
        if abs(norm - 1) > 1e-6:
            raise self.error(key, f"must be a unit quaternion [w, x, y, z], got norm {norm:.6g}")
        return q, norm

    # -- containers ----------------------------------------------------------
    def sub(self, key: str, default: Any = ...) -> "Reader":
        v = self.raw(key, default)
        child = Reader(v, self._p(key))
        self.children.append(child)
        return child

    def seq(self, key: str, default: Any = ..., *, length: int | None = None, min_length: int = 0) -> list:
        v = self.raw(key, default)
        return check_seq(v, self._p(key), length=length, min_length=min_length)

    def vector(self, key: str, default: Any = ..., *, length: int = 3) -> list[float]:
        v = self.seq(key, default, length=length)
        return [check_number(x, f"{self._p(key)}[{i}]") for i, x in enumerate(v)]

    def items(self, key: str, default: Any = ...) -> list["Reader"]:
        out = []
        for i, item in enumerate(self.seq(key, default)):
            child = Reader(item, f"{self._p(key)}[{i}]")
            self.children.append(child)
            out.append(child)
        return out

    def mapping(self, key: str, default: Any = ...) -> "Reader":
        return self.sub(key, default)

    def finish(self) -> None:
        """Raise on keys nobody read (typos), recursively."""
        extra = sorted(set(map(str, self.data)) - self.used)     # a declared key given but not read is still an error
        valid = self.used | self.known
        if extra:
            import difflib
            close = difflib.get_close_matches(extra[0], sorted(valid), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ";"
            raise SceneError(f"{self._p(extra[0])}: unknown key {extra[0]!r}{hint} expected one of "
                             f"{', '.join(sorted(valid)) or '(none)'}")
        for c in self.children:
            c.finish()


_NUMERIC = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")

LIMIT = 1e15
"""Largest magnitude of any number in a scene (SI values: a stiffness, a modulus, a time). Beyond it
the model's products (E I / L^3, k / m, omega^2 t^2) overflow or lose every digit; 2^63 and 1e308 are
typing errors, not bodies."""
TINY = 1e-30
"""Smallest magnitude of a nonzero scene number (1e-320 is subnormal; its cube is 0)."""


def check_number(v: Any, path: str, *, min=None, min_exclusive=None, max=None, integer=False) -> float:
    """A finite number within :data:`LIMIT` and the given bounds, as float (int if ``integer``).

    Parameters
    ----------
    v : object
        The value (a numeric string such as ``7.0e10`` counts as a number).
    path : str
        Its key path, for messages.
    min, min_exclusive, max : float, optional
        Bounds.
    integer : bool
        A whole number is required (returned as int).

    Returns
    -------
    float or int

    Raises
    ------
    SceneError
        Naming ``path``, the value and what is expected.
    """
    if isinstance(v, str) and _NUMERIC.match(v.strip()):
        try:
            v = float(v)  # YAML 1.1 reads 7.0e10 (no sign in the exponent) as a string
        except OverflowError:
            v = math.inf
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SceneError(f"{path}: must be a {'whole ' if integer else ''}number, got {_show(v)}")
    if isinstance(v, int) and abs(v) > LIMIT:
        raise SceneError(f"{path}: must be at most {LIMIT:g} in magnitude (scene numbers are SI values), got "
                         f"{_show(v)}")
    if not math.isfinite(v):
        raise SceneError(f"{path}: must be finite, got {v}")
    if abs(v) > LIMIT:
        raise SceneError(f"{path}: must be at most {LIMIT:g} in magnitude (scene numbers are SI values), got {v:g}")
    if v != 0 and abs(v) < TINY:
        raise SceneError(f"{path}: must be 0 or at least {TINY:g} in magnitude (smaller values vanish in the "
                         f"model's products, e.g. rho A L^3), got {v:g}")
    v = 0.0 if v == 0 else v   # -0.0 is 0 (a divisor or a sign test must not see the difference)
    if integer and int(v) != v:
        raise SceneError(f"{path}: must be a whole number, got {v}")
    if min_exclusive is not None and not v > min_exclusive:
        raise SceneError(f"{path}: must be > {min_exclusive:g}, got {v:g}")
    if min is not None and not v >= min:
        raise SceneError(f"{path}: must be >= {min:g}, got {v:g}")
    if max is not None and not v <= max:
        raise SceneError(f"{path}: must be <= {max:g}, got {v:g}")
    return int(v) if integer else float(v)


def check_seq(v: Any, path: str, *, length: int | None = None, min_length: int = 0) -> list:
    if not isinstance(v, (list, tuple)):
        raise SceneError(f"{path}: must be a list, got {_show(v)}")
    if length is not None and len(v) != length:
        raise SceneError(f"{path}: must have {length} entries, got {len(v)}")
    if len(v) < min_length:
        raise SceneError(f"{path}: must have at least {min_length} entries, got {len(v)}")
    return list(v)


def check_expression(v: Any, path: str, names: Iterable[str]):
    if isinstance(v, bool) or not isinstance(v, (str, int, float)):
        raise SceneError(f"{path}: must be a number or an expression string, got {_show(v)}")
    try:
        return ex.parse(v, names)
    except ex.ExpressionError as e:
        raise SceneError(f"{path}: {e}, got {_show(v)}") from None


def check_point_names(r: Reader, names: Iterable, *, show: bool = True) -> None:
    """Raise unless every material point name in ``names`` (the keys of mapping ``r``) is an identifier.

    Parameters
    ----------
    r : Reader
        The ``points`` mapping (its path prefixes the message).
    names : iterable
        The point names.
    show : bool
        Whether the message ends with the offending name (``, got 'x y'``).

    Raises
    ------
    SceneError
        Naming the first offending point.
    """
    for k in names:
        if not (isinstance(k, str) and k.isidentifier()):
            raise SceneError(f"{r.path}.{k}: point names must be identifiers" + (f", got {k!r}" if show else ""))
