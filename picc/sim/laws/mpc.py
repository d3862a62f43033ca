"""f_x by model-predictive control, in the paper's spirit (Section 5, after
Liu et al. 2015 and Godbole 1994): the reference velocity varies with the
tracking error, and so do the weights Q and R.

Model (per vehicle, discretised by zero-order hold: the matrix exponential of
the augmented system, as python-control's ``c2d`` and scipy's
``cont2discrete`` compute it)::

    z = [e, Δv, a]     e = gap − d_x,  Δv = v_L − v,  a = own actual acceleration
    ė = Δv    Δv̇ = a_L − a    ȧ = (u − a) / τ          (a_L held over the horizon)

Cost over N steps of ``dt``::

    Σ q_e e_k² + q_v (Δv_k − Δv_ref)² + r (u_k − a_L)² + r_j (u_k − u_{k−1})²
    Δv_ref = −clip(k_e e_0, ±Δv_max)       the reference velocity: v_L + k_e e_0
    w = min(|e_0| / e_scale, 1) in steps of 1/4     q_v = 1 + 4w, q_e = 1 − 0.7w, r = 0.5 + (1 − w)

Constraints: −brake_max ≤ u ≤ accel_max (the car's limits) and the jerk
|u_k − u_{k−1}| ≤ j_max·dt.  Each vehicle's QP (N variables, 2N two-sided
constraints) is solved exactly by a compiled primal active-set method
(:func:`picc.sim._kernels.mpc_solve`) from its previous solution, at the MPC
rate (10 Hz by default), for the vehicles that have a target; between solves
the first move is held.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from picc.sim import kernel
from picc.sim.laws.base import Array, Index, LongInputs

# scipy is imported only when a scenario binds an MPC law (for the model's
# discretisation): it costs start-up that a PID-only run does not need

HORIZON = 20
K_E = 0.25           # [1/s]
DV_MAX = 5.0         # [m/s]
E_SCALE = 5.0        # [m]
R_JERK = 2.0
JERK_MAX = 12.0      # [m/s³]
W_LEVELS = 4
MAX_ITER = 200      # active-set steps per QP (it takes a few; 2n constraints)


@lru_cache(maxsize=64)
def model(tau_s: float, dt: float) -> tuple[Array, Array, Array]:
    """(A_d, B_d, E_d) of the gap-error model for actuator lag ``tau_s``, step ``dt``."""
    from scipy.linalg import expm

    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, -1.0 / tau_s]])
    B = np.array([[0.0, 0.0], [0.0, 1.0], [1.0 / tau_s, 0.0]])     # inputs u, a_L
    # zero-order hold: expm(dt [[A, B], [0, 0]]) = [[A_d, B_d], [0, I]]
    em = np.vstack((np.hstack((A, B)), np.zeros((2, 5))))
    ms = expm(dt * em)[:3, :]
    Ad, Bd = ms[:, :3], ms[:, 3:]
    return Ad, Bd[:, [0]], Bd[:, [1]]


def prediction(Ad: Array, Bd: Array, Ed: Array, n: int) -> tuple[Array, Array, Array]:
    """Z = Φ z0 + Γ U + Ψ a_L over ``n`` steps (Z stacks z_1..z_n)."""
    Phi = np.zeros((3 * n, 3))
    Gam = np.zeros((3 * n, n))
    Psi = np.zeros((3 * n, 1))
    Ak = np.eye(3)
    powers = [np.eye(3)]
    for k in range(n):
        Ak = Ad @ Ak
        powers.append(Ak)
        Phi[3 * k:3 * k + 3] = Ak
    for k in range(n):
        for i in range(k + 1):
            Gam[3 * k:3 * k + 3, i] = (powers[k - i] @ Bd)[:, 0]
        Psi[3 * k:3 * k + 3] = sum(powers[k - i] @ Ed for i in range(k + 1))
    return Phi, Gam, Psi


class MPC:
    """Gap keeping by MPC for the vehicles ``idx`` (one QP for all of them)."""

    name = "mpc"
    serves = ("f_x",)

    def __init__(self, idx: Index, tau_s: Array, accel_max: Array, brake_max: Array,
                 dt: float = 0.1, horizon: int = HORIZON) -> None:
        self.idx = idx
        self.dt = dt
        self.n = n = horizon
        m = len(idx)
        self.u_prev = np.zeros(m)
        self.u_lo = -np.asarray(brake_max, dtype=float)
        self.u_hi = np.asarray(accel_max, dtype=float)
        D = np.eye(n) - np.eye(n, k=-1)
        Phi, GeT, GvT, PsiE, PsiV, Ge, Gv = [], [], [], [], [], [], []
        for j in range(m):
            Ad, Bd, Ed = model(float(tau_s[j]), dt)
            ph, gam, psi = prediction(Ad, Bd, Ed, n)
            Phi.append(ph)
            GeT.append(gam[0::3].T)
            GvT.append(gam[1::3].T)
            PsiE.append(psi[0::3, 0])
            PsiV.append(psi[1::3, 0])
            Ge.append(gam[0::3].T @ gam[0::3])
            Gv.append(gam[1::3].T @ gam[1::3])
        self.Phi = np.array(Phi).reshape(m, 3 * n, 3)
        self.GeT = np.array(GeT).reshape(m, n, n)
        self.GvT = np.array(GvT).reshape(m, n, n)
        self.PsiE = np.array(PsiE).reshape(m, n)
        self.PsiV = np.array(PsiV).reshape(m, n)
        # the Hessian of each vehicle's QP in each of the W_LEVELS + 1 weight
        # bands, and its inverse (the solver works in the range space)
        jerk = R_JERK * (D.T @ D)
        self.H = np.zeros((m, W_LEVELS + 1, n, n))
        for j in range(m):
            for band in range(W_LEVELS + 1):
                w = band / W_LEVELS
                self.H[j, band] = ((1.0 - 0.7 * w) * Ge[j] + (1.0 + 4.0 * w) * Gv[j]
                                   + (0.5 + (1.0 - w)) * np.eye(n) + jerk)
        self.Hinv = np.linalg.inv(self.H) if m else self.H.copy()
        jd = JERK_MAX * dt
        self.l0 = np.concatenate([np.concatenate([np.full(n, self.u_lo[j]), np.full(n, -jd)])
                                  for j in range(m)]) if m else np.zeros(0)
        self.u0 = np.concatenate([np.concatenate([np.full(n, self.u_hi[j]), np.full(n, jd)])
                                  for j in range(m)]) if m else np.zeros(0)
        self.first_jerk = np.arange(m) * 2 * n + n   # the row of u_0 − u_prev, per vehicle
        self.x = np.zeros((m, n))                    # each vehicle's last solution
        self.warm = np.zeros(m, dtype=bool)          # ... and whether it starts the next
        self.solves = 0
        self.failures = 0

    def compute(self, inp: LongInputs) -> Array:
        """Solve the QPs; returns each vehicle's first move [m/s²]."""
        i = self.idx
        if not len(i):
            return np.zeros(0)
        # the terms and the solver are compiled (picc.sim.kernel.mpc_solve); a
        # vehicle without a target is not solved for
        first = np.empty(len(i))
        valid = np.empty(len(i), dtype=bool)
        failed = kernel.mpc_solve(
            i, inp.gap, inp.d_x, inp.v_target, inp.v, inp.a_target, inp.a, self.u_prev,
            self.Phi, self.GeT, self.GvT, self.PsiE, self.PsiV, self.l0, self.u0,
            self.first_jerk, K_E, DV_MAX, E_SCALE, W_LEVELS, R_JERK, self.H, self.Hinv,
            self.x, self.warm, MAX_ITER, first, valid)
        self.solves += 1
        self.failures += failed
        # an inactive vehicle's last move tracks its actual acceleration, so the
        # jerk constraint starts from where the car is when the law takes over
        first = np.where(valid, np.clip(first, self.u_lo, self.u_hi),
                         np.clip(inp.a[i], self.u_lo, self.u_hi))
        self.u_prev = first
        return first
