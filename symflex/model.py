"""The data a built model carries: the layout of its vectors and its named CasADi functions.

The functions themselves are made by :mod:`symflex.system` (the tree of bodies) and
:mod:`symflex.functions` (the named forms of its equations).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import ParameterLayout


class FrozenEntry(dict):
    """A read-only dict (an input's unit and bounds) that can sit in a frozen, hashable layout."""

    def __hash__(self):
        return hash(tuple(sorted(self.items())))

    def _ro(self, *a, **k):
        raise TypeError("a layout entry is read-only")
    __setitem__ = __delitem__ = update = pop = popitem = setdefault = clear = _ro


@dataclass(frozen=True)
class Layout:
    """Names of the entries of x, z, p, y and u, in order, the typed parameter entries and the
    inputs' units and bounds (also written to the manifest)."""

    kind: str          # free3d | planar | prescribed (one-body roots) | multibody
    x: tuple
    z: tuple
    p: tuple
    y: tuple
    n_q: int
    n_w: int
    n_modes: int
    n_lambda: int
    params: ParameterLayout | None = None
    u: tuple = ()               # input names (scene_inputs), the order of u
    u_entries: tuple = ()       # per input: {"name", "unit", "min", "max", "description"}

    def to_dict(self) -> dict:
        d = {"kind": self.kind, "x": list(self.x), "z": list(self.z), "p": list(self.p), "y": list(self.y),
             "n_q": self.n_q, "n_w": self.n_w, "n_modes": self.n_modes, "n_lambda": self.n_lambda}
        if self.params is not None:
            d["p_entries"] = self.params.to_list()
        if self.u:
            d["u"], d["u_entries"] = list(self.u), [dict(e) for e in self.u_entries]
        return d

    @staticmethod
    def from_dict(d: dict) -> "Layout":
        params = ParameterLayout.from_list(d["p_entries"]) if "p_entries" in d else None
        return Layout(d["kind"], tuple(d["x"]), tuple(d["z"]), tuple(d["p"]), tuple(d["y"]),
                      d["n_q"], d["n_w"], d["n_modes"], d["n_lambda"], params, tuple(d.get("u", ())),
                      tuple(FrozenEntry(e) for e in d.get("u_entries", ())))


@dataclass(frozen=True)
class CasadiModel:
    name: str
    layout: Layout
    functions: dict


def modal_damping(Me: np.ndarray, K: np.ndarray, ratio: float) -> np.ndarray:
    """C = Me Phi diag(2 zeta omega) Phi^T Me for mass-normalised eigenvectors Phi of (K, Me)."""
    import scipy.linalg as sla
    w2, Phi = sla.eigh(K, Me)
    om = np.sqrt(np.clip(w2, 0, None))
    return Me @ Phi @ np.diag(2 * ratio * om) @ Phi.T @ Me
