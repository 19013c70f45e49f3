"""The discretized body every source reduces to.

A body source (lumped masses, an analytic beam, finite-element matrices)
produces a :class:`ModalBody`: node positions, a scalar nodal mass form, mode
vectors at the nodes, the modal stiffness, and named material points. Every
inertia invariant of docs/theory.md section 2 is a bilinear form of fields over the
nodes with that mass form::

    integral(f . g dm) = sum_pq mass_form[p, q] * f_p . g_q

so lumped bodies and quadrature rules (diagonal mass form) and consistent
finite-element mass matrices (full mass form) are treated alike.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace

import numpy as np


def symmetrize(a: np.ndarray, k: int) -> np.ndarray:
    """The mean of ``a`` over the permutations of its first ``k`` (mode) axes."""
    perms = list(itertools.permutations(range(k)))
    return sum(np.transpose(a, p + tuple(range(k, a.ndim))) for p in perms) / len(perms)


@dataclass(frozen=True)
class MaterialPoint:
    """A named material point of a body.

    Attributes
    ----------
    position : (3,) undeformed position in the body's frame, m.
    modes : (n, 3) displacement of the point in each mode.
    rotations : (n, 3) small rotation of the material at the point in each
        mode (for beams: the slopes), zeros where the source has none.
    second_order : optional (n, n, 3) second-order displacement psi2_ij at the
        point (see ModalBody.second_order): u = U eta + 1/2 eta^T psi2 eta.
    fourth_order : optional (n, n, n, n, 3) fourth-order displacement psi4_ijkl at the point
        (see ModalBody.fourth_order).
    """

    position: np.ndarray
    modes: np.ndarray
    rotations: np.ndarray
    second_order: np.ndarray | None = None
    fourth_order: np.ndarray | None = None


@dataclass(frozen=True)
class ModalBody:
    """A flexible body as nodes, a mass form and mode vectors.

    Attributes
    ----------
    name : body name (scene key).
    nodes : (N, 3) undeformed node positions in the body frame, m.
    mass_form : (N, N) symmetric positive semi-definite scalar nodal mass
        matrix, kg (diagonal for point masses and quadrature rules).
    modes : (n, N, 3) mode vectors at the nodes (dimensionless shape times
        the modal coordinate's unit).
    stiffness : (n, n) modal stiffness, symmetric, N/m per unit modal
        coordinate squared.
    central_inertia : (3, 3) rigid inertia that the nodes do not carry and
        that does not depend on the origin (e.g. the cross-section inertia of
        a beam whose nodes lie on its axis), kg m^2.
    modal_mass : optional (n, n) exact modal mass overriding the nodal sum
        (finite elements with rotational DOFs), kg.
    points : named material points.
    frequencies_hz : natural frequencies the source computed for its modes
        (for reports; the equations use ``stiffness`` and the mass form).
    second_order : optional (n, n, N, 3) second-order shape functions psi2_ij,
        symmetric in (i, j): the displacement is u = sum psi_i eta_i +
        1/2 sum psi2_ij eta_i eta_j. For a beam, the axial foreshortening
        -1/2 int_0^x (v'^2 + w'^2) that gives geometric (centrifugal) stiffening.
    fourth_order : optional (n, n, n, n, N, 3) fourth-order shapes psi4_ijkl, fully symmetric:
        the displacement gains 1/24 sum psi4_ijkl eta_i eta_j eta_k eta_l (psi4 = d^4 u / d eta^4).
        For an inextensible beam, the next term of the foreshortening, -1/8 int_0^x (v'^2)^2.
        Needs ``second_order``.
    quartic_stiffness : optional (n, n, n, n), fully symmetric: the strain energy gains
        1/24 sum K4_ijkl eta_i eta_j eta_k eta_l (K4 = d^4 U / d eta^4; for a beam the
        curvature's v'^2 v''^2 correction).
    source : short description of where the body came from.
    """

    name: str
    nodes: np.ndarray
    mass_form: np.ndarray
    modes: np.ndarray
    stiffness: np.ndarray
    central_inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    modal_mass: np.ndarray | None = None
    points: dict[str, MaterialPoint] = field(default_factory=dict)
    frequencies_hz: np.ndarray | None = None
    source: str = ""
    second_order: np.ndarray | None = None
    fourth_order: np.ndarray | None = None
    quartic_stiffness: np.ndarray | None = None

    @property
    def n_modes(self) -> int:
        return int(self.modes.shape[0])

    @property
    def n_nodes(self) -> int:
        return int(self.nodes.shape[0])

    def with_(self, **changes) -> "ModalBody":
        """A copy with some fields replaced (the body itself is immutable)."""
        return replace(self, **changes)

    def without_stiffening(self) -> "ModalBody":
        """A copy without the second- and fourth-order shapes and the quartic stiffness (linear kinematics)."""
        return replace(self, second_order=None, fourth_order=None, quartic_stiffness=None)

    def check(self) -> None:
        """Raise ValueError if the arrays are inconsistent."""
        N, n = self.n_nodes, self.n_modes
        if self.nodes.shape != (N, 3):
            raise ValueError(f"body {self.name!r}: nodes must have shape (N, 3), got {self.nodes.shape}")
        if self.mass_form.shape != (N, N):
            raise ValueError(f"body {self.name!r}: mass_form must be {N}x{N}, got {self.mass_form.shape}")
        if not np.allclose(self.mass_form, self.mass_form.T, rtol=1e-10, atol=1e-14 * max(1.0, np.abs(self.mass_form).max())):
            raise ValueError(f"body {self.name!r}: mass form is not symmetric")
        if self.modes.shape != (n, N, 3):
            raise ValueError(f"body {self.name!r}: modes must have shape ({n}, {N}, 3), got {self.modes.shape}")
        if self.stiffness.shape != (n, n):
            raise ValueError(f"body {self.name!r}: stiffness must be {n}x{n}, got {self.stiffness.shape}")
        if self.fourth_order is not None:
            if self.second_order is None:
                raise ValueError(f"body {self.name!r}: fourth-order shapes need second-order shapes")
            if self.fourth_order.shape != (n, n, n, n, N, 3):
                raise ValueError(f"body {self.name!r}: fourth_order must have shape {(n, n, n, n, N, 3)}, "
                                 f"got {self.fourth_order.shape}")
        if self.quartic_stiffness is not None and self.quartic_stiffness.shape != (n, n, n, n):
            raise ValueError(f"body {self.name!r}: quartic_stiffness must have shape {(n,) * 4}, "
                             f"got {self.quartic_stiffness.shape}")
        for pname, pt in self.points.items():
            if pt.modes.shape != (n, 3) or pt.rotations.shape != (n, 3):
                raise ValueError(f"body {self.name!r}: point {pname!r} must carry ({n}, 3) modes and rotations")
