"""Independent nonlinear reference for the spin-up of a rotating cantilever (in-plane bending).

Problem: Kane, Ryan & Banerjee (1987), "Dynamics of a cantilever beam attached to a moving
base", J. Guidance 10(2). A uniform, inextensible cantilever is clamped at radius 0 to a hub
that rotates about the fixed z axis with the prescribed angle theta(t); the beam bends in the
plane of rotation; no gravity.

This module deliberately does **not** import symflex: it is a hand-derived, geometrically
exact "rigid finite element" (discrete hinge) model.

Model
-----
The beam is cut into N rigid segments of length D = L/N, mass m = rho*A*D, centroidal rotary
inertia J = m*D**2/12 (``rotary_inertia=True``, default; ``False`` gives the point-mass /
slender-segment limit J = 0). Segment k (k = 1..N, clamp end first) has the absolute
(inertial) angle ``phi_k = theta(t) + beta_k``; the ``beta_k`` (absolute angles measured in
the hub frame) are the generalized coordinates. With e(phi) = (cos phi, sin phi) the joint
positions are r_0 = 0, r_k = r_{k-1} + D e(phi_k), and the segment centre is
c_k = r_{k-1} + (D/2) e(phi_k), hence

    dc_k/dt = sum_j a_kj phi_j' e_perp(phi_j),  a_kj = D (j<k), D/2 (j=k), 0 (j>k).

Kinetic energy  T = 1/2 phi'^T M(phi) phi'  with

    M_ij = m C_ij cos(phi_i - phi_j) + J delta_ij,   C = a^T a,
    C_ij = D^2 (N - max(i,j) + 1/2)  (i != j),   C_ii = D^2 (N - i + 1/4)   (1-based).

Strain energy  V = 1/2 k_1 beta_1^2 + 1/2 sum_{k>=2} k_k (beta_k - beta_{k-1})^2, with
k_k = EI/D for the interior hinges and k_1 = 2 EI/D at the clamp (the clamp hinge represents
only the half segment [0, D/2]; with that choice the static compliance is the trapezoidal rule
of the Euler-Bernoulli compliance and the model converges with O(D^2)).

Lagrange's equations (theta prescribed, so d/dt of the phi are theta' + beta'):

    M(phi) (beta'' + theta'' 1) + S(phi) (phi')^2 + K beta = Q,
    S_ij = m C_ij sin(phi_i - phi_j),     (phi')^2 taken elementwise,

which contains the centrifugal, Coriolis and Euler (theta'') effects exactly, and centrifugal
stiffening automatically (no linearization anywhere). Treating theta as a coordinate as well,
its Lagrange equation gives the hub torque (torque applied by the hub to the beam):

    tau = dH/dt = sum_i [M phi'' + S phi'^2]_i = -sum_i dV/dbeta_i = -k_1 beta_1,

H = sum_ij M_ij phi_j' the angular momentum of all segments about the axis. The work of the
hub, W = int tau theta' dt, is integrated as an extra state; W = Delta(T + V) is a check.

Tip position in the hub frame: x_tip = D sum cos(beta_k), y_tip = D sum sin(beta_k).

Integration: scipy ``solve_ivp`` with Radau and an analytic Jacobian (the chain's highest
frequencies grow like N^2, so an explicit method is step-limited by stability), split at t = Ts
where the third derivative of theta jumps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

# Kane, Ryan & Banerjee (1987) data
BEAM = dict(L=8.0, E=6.8952e10, rho=2766.67, A=7.2968e-5, I=8.2189e-9)
SPINUP = dict(Ts=15.0, Omega_s=4.0)
T_END = 20.0
DEFAULT_N = 40


# ----------------------------------------------------------------------------------------
# prescribed hub motion
# ----------------------------------------------------------------------------------------
def hub_motion(t, Ts=SPINUP["Ts"], Omega_s=SPINUP["Omega_s"]):
    """theta, theta', theta'' of the prescribed spin-up (arrays or scalars)."""
    t = np.asarray(t, dtype=float)
    w = 2.0 * math.pi / Ts
    c = Omega_s / Ts
    up = t <= Ts
    th = np.where(up, c * (0.5 * t**2 + (np.cos(w * t) - 1.0) / w**2),
                  0.5 * Omega_s * Ts + Omega_s * (t - Ts))
    om = np.where(up, c * (t - np.sin(w * t) / w), Omega_s)
    al = np.where(up, c * (1.0 - np.cos(w * t)), 0.0)
    if th.ndim == 0:
        return float(th), float(om), float(al)
    return th, om, al


def constant_spin(Omega):
    """A hub motion with constant angular speed (for linearization about steady rotation)."""
    def motion(t):
        return Omega * t, Omega, 0.0
    return motion


# ----------------------------------------------------------------------------------------
# the chain
# ----------------------------------------------------------------------------------------
@dataclass
class Chain:
    n: int
    L: float = BEAM["L"]
    E: float = BEAM["E"]
    rho: float = BEAM["rho"]
    A: float = BEAM["A"]
    I: float = BEAM["I"]
    rotary_inertia: bool = True
    root_factor: float = 2.0   # clamp hinge stiffness = root_factor * EI/D

    def __post_init__(self):
        n = self.n
        self.D = self.L / n
        self.m = self.rho * self.A * self.D
        self.J = self.m * self.D**2 / 12.0 if self.rotary_inertia else 0.0
        self.EI = self.E * self.I
        idx = np.arange(1, n + 1)
        mx = np.maximum.outer(idx, idx)
        C = self.D**2 * (n - mx + 0.5)
        C[idx - 1, idx - 1] = self.D**2 * (n - idx + 0.25)
        self.mC = self.m * C
        k = np.full(n, self.EI / self.D)
        k[0] = self.root_factor * self.EI / self.D
        self.k = k
        # stiffness matrix of V = 1/2 sum k_j (beta_j - beta_{j-1})^2, beta_0 = 0
        K = np.diag(k + np.append(k[1:], 0.0))
        K -= np.diag(k[1:], 1) + np.diag(k[1:], -1)
        self.K = K
        self.Jeye = self.J * np.eye(n)

    # -- kinematics / energies -------------------------------------------------------
    def mass_matrix(self, beta):
        d = beta[:, None] - beta[None, :]
        return self.mC * np.cos(d) + self.Jeye

    def tip_hub(self, beta):
        """(x, y) of the tip in the hub frame; beta may be (n,) or (n, nt)."""
        return self.D * np.cos(beta).sum(axis=0), self.D * np.sin(beta).sum(axis=0)

    def kinetic(self, beta, phid):
        return 0.5 * phid @ self.mass_matrix(beta) @ phid

    def strain(self, beta):
        rel = np.diff(np.concatenate(([0.0], beta)))
        return 0.5 * np.sum(self.k * rel**2)

    def angular_momentum(self, beta, phid):
        return np.sum(self.mass_matrix(beta) @ phid)

    # -- dynamics ---------------------------------------------------------------------
    def _parts(self, beta, betad, thd):
        d = beta[:, None] - beta[None, :]
        Cc = self.mC * np.cos(d)
        S = self.mC * np.sin(d)
        M = Cc + self.Jeye
        phid = thd + betad
        return Cc, S, M, phid

    def rhs(self, t, y, motion):
        n = self.n
        beta, betad = y[:n], y[n:2 * n]
        _, thd, thdd = motion(t)
        _, S, M, phid = self._parts(beta, betad, thd)
        h = -self.K @ beta - S @ phid**2
        phidd = np.linalg.solve(M, h)
        out = np.empty_like(y)
        out[:n] = betad
        out[n:2 * n] = phidd - thdd
        out[2 * n] = -self.k[0] * beta[0] * thd   # hub power tau * theta'
        return out

    def jac(self, t, y, motion):
        n = self.n
        beta, betad = y[:n], y[n:2 * n]
        _, thd, _ = motion(t)
        Cc, S, M, phid = self._parts(beta, betad, thd)
        p2 = phid**2
        h = -self.K @ beta - S @ p2
        phidd = np.linalg.solve(M, h)
        # d h / d beta: -K - d(S p2)/dbeta ;  d(S p2)_i/dphi_k = delta_ik (Cc p2)_i - Cc_ik p2_k
        dh = -self.K - np.diag(Cc @ p2) + Cc * p2[None, :]
        # (dM/dphi_k phidd)_i = S_ik phidd_k - delta_ik (S phidd)_i
        dMa = S * phidd[None, :] - np.diag(S @ phidd)
        Jb = np.linalg.solve(M, dh - dMa)
        Jbd = np.linalg.solve(M, -2.0 * S * phid[None, :])
        Jm = np.zeros((2 * n + 1, 2 * n + 1))
        Jm[:n, n:2 * n] = np.eye(n)
        Jm[n:2 * n, :n] = Jb
        Jm[n:2 * n, n:2 * n] = Jbd
        Jm[2 * n, 0] = -self.k[0] * thd
        return Jm

    def linear_frequencies(self, Omega=0.0, numerical=True, eps=1e-7):
        """Small-amplitude frequencies [rad/s] about steady rotation at constant Omega.

        numerical=True: central-difference Jacobian of the full nonlinear right-hand side about
        beta = 0 (the radial equilibrium); False: the closed form
        K + Omega^2 m (diag(C 1) - C) with mass matrix M(0).
        """
        n = self.n
        if numerical:
            motion = constant_spin(Omega)
            y0 = np.zeros(2 * n + 1)
            A = np.empty((2 * n, 2 * n))
            for j in range(2 * n):
                dy = np.zeros(2 * n + 1)
                dy[j] = eps
                A[:, j] = (self.rhs(0.0, y0 + dy, motion) - self.rhs(0.0, y0 - dy, motion))[:2 * n] / (2 * eps)
            # first-order form [0 I; -M^-1 Keff  -M^-1 G]; G = 0 here (planar, beta=0)
            Keff = -A[n:, :n]
            lam = np.linalg.eigvals(Keff)
        else:
            M0 = self.mC + self.Jeye
            Kc = self.K + Omega**2 * (np.diag(self.mC.sum(axis=1)) - self.mC)
            lam = np.linalg.eigvals(np.linalg.solve(M0, Kc))
        return np.sort(np.sqrt(np.real(lam)))

    def static_tip_load(self, Fx, Fy):
        """Static equilibrium (no rotation) under a tip force (Fx, Fy) fixed in the hub frame.

        Solves K beta = Q(beta), Q_k = D e_perp(beta_k) . F. Returns (beta, x_tip, y_tip).
        """
        D = self.D

        def res(beta):
            return self.K @ beta - D * (-np.sin(beta) * Fx + np.cos(beta) * Fy)

        def jres(beta):
            return self.K - np.diag(D * (-np.cos(beta) * Fx - np.sin(beta) * Fy))

        beta = fsolve(res, np.zeros(self.n), fprime=jres, xtol=1e-14)
        x, y = self.tip_hub(beta)
        return beta, x, y


# ----------------------------------------------------------------------------------------
# simulation API
# ----------------------------------------------------------------------------------------
_CACHE: dict = {}


def _beam_kwargs(beam):
    kw = dict(BEAM)
    unknown = set(beam) - set(BEAM) - {"rotary_inertia", "root_factor", "Ts", "Omega_s"}
    if unknown:
        raise TypeError(f"unknown parameters {sorted(unknown)}")
    for key in BEAM:
        if key in beam:
            kw[key] = beam[key]
    for key in ("rotary_inertia", "root_factor"):
        if key in beam:
            kw[key] = beam[key]
    return kw


def simulate(t_eval, n_segments=DEFAULT_N, method="Radau", rtol=1e-10, atol=1e-12, **beam):
    """Integrate the spin-up; returns a dict of arrays at t_eval (sorted, within [0, ...]).

    keys: t, beta (n, nt), betad, x_tip, y_tip (hub frame), torque, work, kinetic, strain,
    angular_momentum, theta, omega, nfev, njev, chain.
    """
    t_eval = np.atleast_1d(np.asarray(t_eval, dtype=float))
    Ts = beam.get("Ts", SPINUP["Ts"])
    Om = beam.get("Omega_s", SPINUP["Omega_s"])
    kw = _beam_kwargs(beam)
    key = (tuple(t_eval), n_segments, method, rtol, atol, tuple(sorted(kw.items())), Ts, Om)
    if key in _CACHE:
        return _CACHE[key]
    chain = Chain(n_segments, **kw)
    n = chain.n

    def motion(t):
        return hub_motion(t, Ts, Om)

    tf = float(t_eval.max())
    breaks = [0.0] + ([Ts] if 0.0 < Ts < tf else []) + [tf]
    y = np.zeros(2 * n + 1)
    ys = np.full((2 * n + 1, t_eval.size), np.nan)
    nfev = njev = 0
    opts = dict(method=method, rtol=rtol, atol=atol, args=(motion,))
    if method in ("Radau", "BDF", "LSODA"):
        opts["jac"] = chain.jac
    for a, b in zip(breaks[:-1], breaks[1:]):
        sel = (t_eval >= a) & (t_eval <= b) if a == 0.0 else (t_eval > a) & (t_eval <= b)
        tp = np.union1d(t_eval[sel], [b])
        sol = solve_ivp(chain.rhs, (a, b), y, t_eval=tp, **opts)
        if not sol.success:
            raise RuntimeError(sol.message)
        ys[:, sel] = sol.y[:, np.isin(tp, t_eval[sel])]
        y = sol.y[:, -1]
        nfev += sol.nfev
        njev += sol.njev
    beta, betad, work = ys[:n], ys[n:2 * n], ys[2 * n]
    th, om, _ = hub_motion(t_eval, Ts, Om)
    x, yt = chain.tip_hub(beta)
    phid = betad + om[None, :]
    kin = np.array([chain.kinetic(beta[:, i], phid[:, i]) for i in range(t_eval.size)])
    stn = np.array([chain.strain(beta[:, i]) for i in range(t_eval.size)])
    H = np.array([chain.angular_momentum(beta[:, i], phid[:, i]) for i in range(t_eval.size)])
    out = dict(t=t_eval, beta=beta, betad=betad, x_tip=x, y_tip=yt,
               torque=-chain.k[0] * beta[0], work=work, kinetic=kin, strain=stn,
               angular_momentum=H, theta=th, omega=om, nfev=nfev, njev=njev, chain=chain)
    _CACHE[key] = out
    return out


def tip_deflection(t_eval, n_segments=DEFAULT_N, return_x=False, **beam):
    """Hub-frame y coordinate of the tip (in-plane transverse deflection) at t_eval [m].

    With return_x=True returns (x_tip, y_tip) (x along the undeformed beam axis).
    """
    r = simulate(t_eval, n_segments, **beam)
    return (r["x_tip"], r["y_tip"]) if return_x else r["y_tip"]


def tip_axial(t_eval, n_segments=DEFAULT_N, **beam):
    """Hub-frame x coordinate of the tip [m] (L minus the foreshortening)."""
    return simulate(t_eval, n_segments, **beam)["x_tip"]


def hub_torque(t_eval, n_segments=DEFAULT_N, **beam):
    """Torque about z [N m] the hub applies to the beam to drive the prescribed motion."""
    return simulate(t_eval, n_segments, **beam)["torque"]
