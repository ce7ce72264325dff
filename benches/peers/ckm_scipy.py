"""The CKM benchmark case in scipy, the peer siloflow is timed against (issue 19 item 5).

W = 40 d, b = 1.3 d, a 6 d slot in the middle (2D) or a 6 x 6 d orifice (3D, 40 x 40 d),
started from the exact solution at z = 1 d, error = relative L2 at z = 40 d against the
exact image sum; cell-centred grid with reflecting walls, as src/check/ckm.rs. 2D:
Crank-Nicolson with scipy.linalg.solve_banded each step; 3D: Peaceman-Rachford ADI, the
banded solves on all lines at once. Timed: the exact start data and the march (as
siloflow's figures). Usage: python ckm_scipy.py DIM CELLS K [REPEATS]; prints `error seconds`.
"""

import sys
import time

import numpy as np
from scipy.linalg import solve_banded
from scipy.special import erf

W, B, ORIFICE, Z0, Z1 = 40.0, 1.3, 6.0, 1.0, 40.0


def exact_1d(x, tau):
    """The slot's profile across the width: even periodic images of the interval."""
    lo, hi = 0.5 * (W - ORIFICE), 0.5 * (W + ORIFICE)
    s = np.sqrt(4.0 * tau)
    v = np.zeros_like(x)
    for k in range(-3, 4):
        for a, b in ((lo + 2 * k * W, hi + 2 * k * W), (-hi + 2 * k * W, -lo + 2 * k * W)):
            v += 0.5 * (erf((x - a) / s) - erf((x - b) / s))
    return v


def laplacian_1d(v, axis):
    """Second difference with reflecting ends along `axis`."""
    lo = np.take(v, [0], axis=axis)
    hi = np.take(v, [-1], axis=axis)
    left = np.concatenate([lo, np.take(v, range(v.shape[axis] - 1), axis=axis)], axis=axis)
    right = np.concatenate([np.take(v, range(1, v.shape[axis]), axis=axis), hi], axis=axis)
    return left - 2.0 * v + right


def banded(n, c):
    """I - c L in solve_banded's (1, 1) form, reflecting ends."""
    ab = np.zeros((3, n))
    ab[0, 1:] = -c
    ab[2, :-1] = -c
    ab[1, :] = 1.0 + 2.0 * c
    ab[1, 0] = ab[1, -1] = 1.0 + c
    return ab


def run(three_d, n, k):
    h = W / n
    x = (np.arange(n) + 0.5) * h
    dz = k * h
    steps = int(np.ceil((Z1 - Z0) / dz))
    dtau = B * (Z1 - Z0) / steps
    fx = exact_1d(x, B * Z0)
    if not three_d:
        v = fx.copy()
        c = 0.5 * dtau / h**2
        ab = banded(n, c)
        for _ in range(steps):
            v = solve_banded((1, 1), ab, v + c * laplacian_1d(v, 0))
        return v, exact_1d(x, B * Z1)
    v = np.outer(fx, fx)  # v[j, i]: y slow, x fast
    c = 0.5 * dtau / h**2
    ab = banded(n, c)
    for _ in range(steps):
        # (I - c Lx) v* = (I + c Ly) v; (I - c Ly) v' = (I + c Lx) v*.
        rhs = v + c * laplacian_1d(v, 0)
        star = solve_banded((1, 1), ab, rhs.T).T
        rhs = star + c * laplacian_1d(star, 1)
        v = solve_banded((1, 1), ab, rhs)
    e = exact_1d(x, B * Z1)
    return v, np.outer(e, e)


def main():
    three_d = sys.argv[1] == "3"
    n, k = int(sys.argv[2]), float(sys.argv[3])
    repeats = int(sys.argv[4]) if len(sys.argv) > 4 else 5
    times = []
    for _ in range(max(repeats, 1)):
        t = time.perf_counter()
        v, exact = run(three_d, n, k)
        times.append(time.perf_counter() - t)
    error = np.sqrt(np.sum((v - exact) ** 2) / np.sum(exact**2))
    print(f"{error:.4e} {sorted(times)[len(times) // 2]:.6e}")


if __name__ == "__main__":
    main()
