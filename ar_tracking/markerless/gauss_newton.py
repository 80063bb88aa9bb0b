"""The refinement's robust Levenberg-Marquardt over fixed edge hypotheses, compiled (numba).

A pass refines a pose from a few hundred edge samples in a dozen iterations of a few dozen small
steps each; in numpy every step is a call costing more than its arithmetic, and the passes
were most of a tracked frame. The kernels are plain loops over scalars: numba compiles numpy's
higher-level functions (linalg, median, where) slowly (with them the first refinement took 39 s to
compile on this machine, without them 20 s), and the set-up compiles them once
(``ar_tracking.compile_kernels``). Poses are left perturbations [t, w] (translation, rotation
about the camera origin, camera axes), as in ``refine``.
"""
import numpy as np
from numba import njit

from ar_tracking.geometry.transforms import rotvec_to_matrix

TUKEY_C = 4.685
# Step (metres and radians) below which the pose has converged.
CONVERGED = 1e-5

_rotvec_to_matrix = njit(rotvec_to_matrix, cache=True)


@njit(cache=True, nogil=True)
def jacobian_row(fx, fy, x, y, z, n0, n1, out):
    """d(ideal pixel . normal)/d[t, w] at camera-frame point (x, y, z), into ``out`` (6,).

    The point moves by dt + w x P, so the row is a = n^T d(pixel)/dP for the translation and
    (P x a) for the rotation.
    """
    a0 = n0 * fx / z
    a1 = n1 * fy / z
    a2 = -(a0 * x + a1 * y) / z
    out[0], out[1], out[2] = a0, a1, a2
    out[3], out[4], out[5] = y * a2 - z * a1, z * a0 - x * a2, x * a1 - y * a0


@njit(cache=True, nogil=True)
def normal_jacobian(fx, fy, P, normals):
    """(S, 6): ``jacobian_row`` of each camera-frame point P (S, 3) with its image normal (S, 2)."""
    J = np.empty((P.shape[0], 6))
    for i in range(P.shape[0]):
        jacobian_row(fx, fy, P[i, 0], P[i, 1], P[i, 2], normals[i, 0], normals[i, 1], J[i])
    return J


@njit(cache=True, nogil=True)
def _rotation_log(R, out):
    """The rotation vector of a rotation matrix into ``out`` (3,), every angle up to a half turn."""
    v0, v1, v2 = 0.5 * (R[2, 1] - R[1, 2]), 0.5 * (R[0, 2] - R[2, 0]), 0.5 * (R[1, 0] - R[0, 1])
    s = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    angle = np.arctan2(s, c)
    if s > 1e-6:
        out[0], out[1], out[2] = v0 * angle / s, v1 * angle / s, v2 * angle / s
    elif c > 0:
        out[0], out[1], out[2] = v0, v1, v2
    else:
        # A half turn: the axis is the column of R + I (symmetric there) with the largest diagonal.
        k = 0
        for j in range(1, 3):
            if R[j, j] > R[k, k]:
                k = j
        a0, a1, a2 = R[0, k] + (k == 0), R[1, k] + (k == 1), R[2, k] + (k == 2)
        norm = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        out[0], out[1], out[2] = a0 * angle / norm, a1 * angle / norm, a2 * angle / norm


@njit(cache=True, nogil=True)
def pose_offset(R, t, R_from, t_from):
    """(6,) the left perturbation [t, w] that takes the pose (R_from, t_from) to (R, t)."""
    dR = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            for k in range(3):
                dR[i, j] += R[i, k] * R_from[j, k]
    out = np.empty(6)
    for i in range(3):
        out[i] = t[i] - (dR[i, 0] * t_from[0] + dR[i, 1] * t_from[1] + dR[i, 2] * t_from[2])
    _rotation_log(dR, out[3:])
    return out


@njit(cache=True, nogil=True)
def _residuals(fx, fy, cx, cy, R, t, points_model, targets_ideal, normals_ideal, valid, r, P):
    """Into r (S,) and P (S, 3): each sample's signed distance to its nearest edge hypothesis, and its
    camera-frame point."""
    for i in range(points_model.shape[0]):
        for a in range(3):
            P[i, a] = (R[a, 0] * points_model[i, 0] + R[a, 1] * points_model[i, 1] + R[a, 2] * points_model[i, 2]
                       + t[a])
        u = P[i, 0] / P[i, 2] * fx + cx
        v = P[i, 1] / P[i, 2] * fy + cy
        r[i] = np.inf
        for m in range(valid.shape[1]):
            if valid[i, m]:
                d = (normals_ideal[i, 0] * (u - targets_ideal[i, m, 0])
                     + normals_ideal[i, 1] * (v - targets_ideal[i, m, 1]))
                if abs(d) < abs(r[i]):
                    r[i] = d


@njit(cache=True, nogil=True)
def _select(values, k):
    """The k-th smallest of ``values`` (reordered in place), Hoare's selection."""
    lo, hi = 0, values.size - 1
    while lo < hi:
        pivot = values[(lo + hi) // 2]
        i, j = lo, hi
        while i <= j:
            while values[i] < pivot:
                i += 1
            while values[j] > pivot:
                j -= 1
            if i <= j:
                values[i], values[j] = values[j], values[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            break
    return values[k]


@njit(cache=True, nogil=True)
def _median_abs(r):
    values = np.abs(r)
    n = values.size
    upper = _select(values, n // 2)
    if n % 2:
        return upper
    # values[:n // 2] now holds the smaller half.
    return 0.5 * (upper + values[:n // 2].max())


@njit(cache=True, nogil=True)
def _tukey(r, floor, weights):
    """Tukey weights of the residuals into ``weights`` at sigma from their median absolute deviation (at least
    ``floor``); returns sigma and how many weights are not zero."""
    sigma = max(1.4826 * _median_abs(r), floor)
    count = 0
    for i in range(r.size):
        u = r[i] / (TUKEY_C * sigma)
        weights[i] = (1 - u * u) ** 2 if abs(u) < 1 else 0.0
        count += weights[i] > 0
    return sigma, count


@njit(cache=True, nogil=True)
def _cost(r, sigma, R, t, R_prior, t_prior, information, free, information_weight):
    """The Tukey cost of the residuals, with a prior (``information`` not empty) its quadratic cost times
    ``information_weight``."""
    cost = 0.0
    for i in range(r.size):
        u2 = min((r[i] / (TUKEY_C * sigma)) ** 2, 1.0)
        cost += 1 - (1 - u2) ** 3
    if information.size:
        x = pose_offset(R, t, R_prior, t_prior)
        for a in range(free.size):
            for b in range(free.size):
                cost += information_weight * x[free[a]] * information[a, b] * x[free[b]]
    return cost


@njit(cache=True, nogil=True)
def _solve(A, b):
    """x with A x = b, Gaussian elimination with partial pivoting (A and b are overwritten)."""
    n = b.size
    for c in range(n):
        p = c
        for i in range(c + 1, n):
            if abs(A[i, c]) > abs(A[p, c]):
                p = i
        for j in range(n):
            A[c, j], A[p, j] = A[p, j], A[c, j]
        b[c], b[p] = b[p], b[c]
        for i in range(c + 1, n):
            f = A[i, c] / A[c, c]
            for j in range(c, n):
                A[i, j] -= f * A[c, j]
            b[i] -= f * b[c]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= A[i, j] * x[j]
        x[i] = s / A[i, i]
    return x


@njit(cache=True, nogil=True)
def _left_step(delta, R, t, R_new, t_new):
    """(R_new, t_new) = exp(delta) (R, t): the pose moved by the left perturbation ``delta`` [t, w]."""
    dR = _rotvec_to_matrix(delta[3:])
    for i in range(3):
        t_new[i] = delta[i]
        for j in range(3):
            R_new[i, j] = dR[i, 0] * R[0, j] + dR[i, 1] * R[1, j] + dR[i, 2] * R[2, j]
            t_new[i] += dR[i, j] * t[j]


@njit(cache=True, nogil=True)
def gauss_newton(fx, fy, cx, cy, T, points_model, targets_ideal, normals_ideal, valid, floor_px, iterations, free,
                 T_prior, information, information_weight, information_scale):
    """Robust Levenberg-Marquardt on the pose parameters ``free`` (indices into [t, w]); returns the 4x4 pose.

    Each iteration every sample takes its hypothesis nearest the model; a step is kept
    only if the Tukey cost falls, so a coarse level full of wrong hypotheses cannot throw
    the pose away. ``targets_ideal`` (S, M, 2), ``normals_ideal`` (S, 2), ``valid`` (S, M).
    With a prior (T_prior and its ``information`` over ``free``; an empty information: none), the
    information times ``information_scale`` x sigma^2 adds to the normal matrix and its quadratic cost,
    times ``information_weight``, to the Tukey cost.
    """
    lam = 1e-3
    n_free = free.size
    S = points_model.shape[0]
    R, t = T[:3, :3].copy(), T[:3, 3].copy()
    R_prior, t_prior = T_prior[:3, :3].copy(), T_prior[:3, 3].copy()
    r, P = np.empty(S), np.empty((S, 3))
    r_new, P_new = np.empty(S), np.empty((S, 3))
    R_new, t_new = np.empty((3, 3)), np.empty(3)
    weights, row = np.empty(S), np.empty(6)
    _residuals(fx, fy, cx, cy, R, t, points_model, targets_ideal, normals_ideal, valid, r, P)
    for _ in range(iterations):
        sigma, count = _tukey(r, floor_px, weights)
        if count < 6:
            break
        cost = _cost(r, sigma, R, t, R_prior, t_prior, information, free, information_weight)
        H, g = np.zeros((n_free, n_free)), np.zeros(n_free)
        for i in range(S):
            if weights[i] > 0:
                jacobian_row(fx, fy, P[i, 0], P[i, 1], P[i, 2], normals_ideal[i, 0], normals_ideal[i, 1], row)
                for a in range(n_free):
                    wa = weights[i] * row[free[a]]
                    g[a] += wa * r[i]
                    for b in range(n_free):
                        H[a, b] += wa * row[free[b]]
        if information.size:
            x = pose_offset(R, t, R_prior, t_prior)
            scale = information_scale * sigma ** 2
            for a in range(n_free):
                for b in range(n_free):
                    H[a, b] += scale * information[a, b]
                    g[a] += scale * information[a, b] * x[free[b]]
        accepted = False
        delta = np.zeros(6)
        for _ in range(5):
            A, b = H.copy(), -g
            for a in range(n_free):
                A[a, a] += lam * H[a, a] + 1e-12
            step = _solve(A, b)
            for a in range(n_free):
                delta[free[a]] = step[a]
            _left_step(delta, R, t, R_new, t_new)
            _residuals(fx, fy, cx, cy, R_new, t_new, points_model, targets_ideal, normals_ideal, valid, r_new, P_new)
            if _cost(r_new, sigma, R_new, t_new, R_prior, t_prior, information, free, information_weight) <= cost:
                R[:], t[:], r[:], P[:] = R_new, t_new, r_new, P_new
                lam = max(lam / 3, 1e-6)
                accepted = True
                break
            lam *= 8
        largest = 0.0
        for a in range(6):
            largest = max(largest, abs(delta[a]))
        if not accepted or largest < CONVERGED:
            break
    out = np.eye(4)
    out[:3, :3] = R
    out[:3, 3] = t
    return out
