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
|u_k − u_{k−1}| ≤ j_max·dt.  All the MPC vehicles' problems are one
block-diagonal QP solved by OSQP, warm-started from the previous solution, at
the MPC rate (10 Hz by default); between solves the first move is held.
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from picc.sim import kernel
from picc.sim.laws.base import Array, Index, LongInputs

if TYPE_CHECKING:
    import osqp

# scipy and OSQP are imported only when a scenario binds an MPC law: together
# they cost most of a second of start-up that a PID-only run does not need

HORIZON = 20
K_E = 0.25           # [1/s]
DV_MAX = 5.0         # [m/s]
E_SCALE = 5.0        # [m]
R_JERK = 2.0
JERK_MAX = 12.0      # [m/s³]
W_LEVELS = 4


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
        rows, cols = np.triu_indices(n)
        order = np.lexsort((rows, cols))            # CSC order: by column, then row
        rows, cols = rows[order], cols[order]
        Phi, GeT, GvT, PsiE, PsiV, Ged, Gvd = [], [], [], [], [], [], []
        for j in range(m):
            Ad, Bd, Ed = model(float(tau_s[j]), dt)
            ph, gam, psi = prediction(Ad, Bd, Ed, n)
            Phi.append(ph)
            GeT.append(gam[0::3].T)
            GvT.append(gam[1::3].T)
            PsiE.append(psi[0::3, 0])
            PsiV.append(psi[1::3, 0])
            Ged.append((gam[0::3].T @ gam[0::3])[rows, cols])
            Gvd.append((gam[1::3].T @ gam[1::3])[rows, cols])
        self.Phi = np.array(Phi).reshape(m, 3 * n, 3)
        self.GeT = np.array(GeT).reshape(m, n, n)
        self.GvT = np.array(GvT).reshape(m, n, n)
        self.PsiE = np.array(PsiE).reshape(m, n)
        self.PsiV = np.array(PsiV).reshape(m, n)
        k = n * (n + 1) // 2
        self.Ged = np.array(Ged).reshape(m, k)
        self.Gvd = np.array(Gvd).reshape(m, k)
        self.Id = (rows == cols).astype(float)
        self.Jd = (R_JERK * (D.T @ D))[rows, cols]
        jd = JERK_MAX * dt
        self.l0 = np.concatenate([np.concatenate([np.full(n, self.u_lo[j]), np.full(n, -jd)])
                                  for j in range(m)]) if m else np.zeros(0)
        self.u0 = np.concatenate([np.concatenate([np.full(n, self.u_hi[j]), np.full(n, jd)])
                                  for j in range(m)]) if m else np.zeros(0)
        self.first_jerk = np.arange(m) * 2 * n + n   # the row of u_0 − u_prev, per vehicle
        self.solver: osqp.OSQP | None = None
        self.solves = 0
        self.refactors = 0
        self.weights_key = b""
        self.failures = 0
        if m:
            import osqp
            from scipy import sparse

            Px0 = self.Ged + self.Gvd + self.Id + self.Jd
            P0 = sparse.block_diag([self._dense(Px0[j], rows, cols) for j in range(m)],
                                   format="csc")
            Ablk = sparse.vstack([sparse.eye(n), sparse.csc_matrix(D)], format="csc")
            A = sparse.block_diag([Ablk] * m, format="csc")
            self.solver = osqp.OSQP()
            self.solver.setup(P=sparse.triu(P0, format="csc"), q=np.zeros(m * n), A=A,
                              l=self.l0, u=self.u0, verbose=False, warm_starting=True,
                              polishing=False, eps_abs=1e-4, eps_rel=1e-4, max_iter=400,
                              check_termination=5)

    def _dense(self, data: Array, rows: np.ndarray, cols: np.ndarray) -> Array:
        M = np.zeros((self.n, self.n))
        M[rows, cols] = data
        return M + np.triu(M, 1).T

    def compute(self, inp: LongInputs) -> Array:
        """Solve the QP; returns each vehicle's first move [m/s²]."""
        if self.solver is None:
            return np.zeros(0)
        i = self.idx
        # the weights are scheduled over W_LEVELS + 1 error bands, so that the
        # QP's matrix (and OSQP's factorisation) changes only when a band does;
        # the terms are computed by a compiled kernel (picc.sim.kernel.mpc_terms)
        q, qe, qv, r, l, u, valid = kernel.mpc_terms(
            i, inp.gap, inp.d_x, inp.v_target, inp.v, inp.a_target, inp.a, self.u_prev,
            self.Phi, self.GeT, self.GvT, self.PsiE, self.PsiV, self.l0, self.u0,
            self.first_jerk, K_E, DV_MAX, E_SCALE, W_LEVELS, R_JERK)
        key = np.stack([qe, qv, r]).tobytes()
        if key != self.weights_key:
            self.weights_key = key
            Px = (qe[:, None] * self.Ged + qv[:, None] * self.Gvd + r[:, None] * self.Id
                  + self.Jd)
            self.solver.update(Px=Px.ravel(), q=q, l=l, u=u)
            self.refactors += 1
        else:
            self.solver.update(q=q, l=l, u=u)
        res = self.solver.solve(raise_error=False)
        self.solves += 1
        if res.x is None or res.info.status_val not in (1, 2):   # solved / solved inaccurate
            self.failures += 1
            first = self.u_prev.copy()                           # keep the last move
        else:
            first = res.x[0::self.n].copy()
        # an inactive vehicle's last move tracks its actual acceleration, so the
        # jerk constraint starts from where the car is when the law takes over
        first = np.where(valid, np.clip(first, self.u_lo, self.u_hi),
                         np.clip(inp.a[i], self.u_lo, self.u_hi))
        self.u_prev = first
        return first
