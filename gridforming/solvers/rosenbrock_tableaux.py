"""Tableaux of the compiled Rosenbrock loop (:func:`~.rosenbrock.ros_core`): Rodas4, ROS34PW2 and
:func:`transformed_tableau` for a method in standard form.

Rodas4: coefficients (a_ij, c_ij, c_i, d_i and the dense-output matrix h_ij) as printed in Hairer's
``rodas.f`` (subroutine ROCOE) and in OrdinaryDiffEq.jl's ``Rodas4Tableau``
(src/tableaus/rosenbrock_tableaus.jl); the two agree to all digits.  They were checked here by
transforming to the standard form (Gamma = (diag(1/gamma) - C)^-1, alpha = A Gamma, b = m Gamma):
the eight order-4 conditions hold to 1e-15, the embedded ones to order 3, and
``tests/test_rosenbrock.py`` measures the orders.  Dense output: Hairer's continuous extension of
order 3, x(t_n + theta h) = (1 - theta) x_n + theta (x_{n+1} + (1 - theta) (H_1 + theta H_2)),
H_r = sum_{j<5} h_rj k_j.

ROS34PW2 (Rang & Angermann, BIT 45, 2005): coefficients in standard form, transformed to the loop's
variables by :func:`transformed_tableau`; dense output cubic Hermite (:data:`DENSE_HERMITE`).

The compiled loop reads :data:`DENSE_H` and the row index ``_META`` as globals, which numba freezes
when it compiles: this file says "numba", so it is part of the source hash that clears the numba
cache when it changes (``gridforming/_numba_cache.py``).
"""

from __future__ import annotations

import numpy as np

GAMMA = 0.25
# transformed coefficients (Hairer's rodas.f, METH = 1): row i = stage i (0-based)
_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1.544, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.9466785280815826, 0.2557011698983284, 0.0, 0.0, 0.0, 0.0],
    [3.314825187068521, 2.896124015972201, 0.9986419139977817, 0.0, 0.0, 0.0],
    [1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950, 0.0, 0.0],
    [1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950, 1.0, 0.0],
])
_C = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [-5.6688, 0.0, 0.0, 0.0, 0.0, 0.0],
    [-2.430093356833875, -0.2063599157091915, 0.0, 0.0, 0.0, 0.0],
    [-0.1073529058151375, -9.594562251023355, -20.47028614809616, 0.0, 0.0, 0.0],
    [7.496443313967647, -10.24680431464352, -33.99990352819905, 11.70890893206160, 0.0, 0.0],
    [8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136,
     -6.058818238834054, 0.0],
])
_CT = np.array([0.0, 0.386, 0.21, 0.63, 1.0, 1.0])  # stage times c_i
_D = np.array([0.25, -0.1043, 0.1035, -0.0362, 0.0, 0.0])  # d_i = sum_j gamma_ij
_B = np.array([1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950, 1.0, 1.0])
_E = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
_H = np.array([
    [10.12623508344586, -7.487995877610167, -34.80091861555747, -7.992771707568823,
     1.025137723295662, 0.0],
    [-0.6762803392801253, 6.087714651680015, 16.43084320892478, 24.76722511418386,
     -6.594389125716872, 0.0],
])
# one array for the compiled loop (any method of at most 6 stages, zero-padded): rows A (0-5),
# C (6-11), c (12), d (13), b (14), e (15), H (16-17, dense output of kind 0), and row 18 =
# [gamma, stages, dense kind (0: the method's H; 1: cubic Hermite), W-method reuse (0/1),
#  error-estimate order q (h_new ~ err^(-1/(q+1)))]
_META = 18
DENSE_H, DENSE_HERMITE = 0, 1
TABLEAU = np.vstack([_A, _C, _CT, _D, _B, _E, _H, np.r_[GAMMA, 6, DENSE_H, 0, 3, 0]])


def transformed_tableau(alpha, gam, b, bhat, gamma: float, dense: int, w_method: bool,
                        q_err: int) -> np.ndarray:
    """The compiled loop's tableau from a Rosenbrock method in standard form (Hairer & Wanner II,
    eq. IV.7.4: (I - h gamma J) k_i = h f(x + sum alpha_ij k_j) + h J sum_{j<i} gamma_ij k_j +
    gamma_i h^2 f_t, x_1 = x + sum b_j k_j, embedded with bhat).

    With Gamma = (gamma_ij) including the diagonal, u = Gamma k (Hairer's transformation, IV.7.23):
    a = alpha Gamma^-1, C = diag(1/gamma) - Gamma^-1, m = b Gamma^-1, e = (b - bhat) Gamma^-1,
    c_i = sum_j alpha_ij, d_i = sum_j gamma_ij."""
    alpha = np.asarray(alpha, float)
    G = np.asarray(gam, float) + gamma * np.eye(len(alpha))
    s = len(alpha)
    Gi = np.linalg.inv(G)
    tab = np.zeros((19, 6))
    tab[0:s, 0:s] = alpha @ Gi
    tab[6:6 + s, 0:s] = np.diag(np.diag(Gi)) - Gi
    tab[12, :s] = alpha.sum(axis=1)
    tab[13, :s] = G.sum(axis=1)
    tab[14, :s] = np.asarray(b, float) @ Gi
    tab[15, :s] = (np.asarray(b, float) - np.asarray(bhat, float)) @ Gi
    tab[_META, :5] = [gamma, s, dense, 1.0 if w_method else 0.0, q_err]
    return tab


# ROS34PW2 (Rang & Angermann, "New Rosenbrock W-methods of order 3 for partial differential
# algebraic equations of index 1", BIT Numer. Math. 45, 2005, 761-787): 4 stages, order 3 for any
# matrix in place of J (a W-method), embedded order 2, L-stable, stiffly accurate (b = last row
# of alpha + gamma).  Standard-form coefficients as published (the same in PETSc's TSROSWRA34PW2).
ROS34PW2_GAMMA = 4.3586652150845900e-01
_RA_ALPHA = np.array([
    [0.0, 0.0, 0.0, 0.0],
    [8.7173304301691801e-01, 0.0, 0.0, 0.0],
    [8.4457060015369423e-01, -1.1299064236484185e-01, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
])
_RA_GAMMA = np.array([  # off-diagonal gamma_ij (the diagonal is ROS34PW2_GAMMA)
    [0.0, 0.0, 0.0, 0.0],
    [-8.7173304301691801e-01, 0.0, 0.0, 0.0],
    [-9.0338057013044082e-01, 5.4180672388095326e-02, 0.0, 0.0],
    [2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01, 0.0],
])
_RA_B = np.array([2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00,
                  4.3586652150845900e-01])
_RA_BHAT = np.array([3.7810903145819369e-01, -9.6042292212423178e-02, 0.5, 2.1793326075422950e-01])
TABLEAU_ROS34PW2 = transformed_tableau(_RA_ALPHA, _RA_GAMMA, _RA_B, _RA_BHAT, ROS34PW2_GAMMA,
                                       DENSE_HERMITE, True, 2)
