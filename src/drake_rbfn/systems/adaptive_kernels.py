"""The adaptation laws' arithmetic in compiled code (Numba), one call per evaluation.

A block's law runs once per control step (sampled) or per integrator stage (continuous) on
a few dozen parameters, where each NumPy call costs about a microsecond: the projected
Slotine-Li law took some twenty of them. Here each evaluation is one call, with the same
formulas, term by term, as the NumPy reference kept beside each block
(:func:`drake_rbfn.systems.slotine_li.project`); they agree to round-off (the sums in
another order), which ``tests/test_slotine_li.py`` checks.

Imported only by the blocks that use it, when they are built: a process that runs none of
them does not load Numba.
"""

from __future__ import annotations

import numba as nb
import numpy as np

_jit = nb.njit(cache=True, nogil=True)


@_jit
def _smoothstep(x):
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


@_jit
def slotine_li_rate(theta, Y, r, gamma, lower, upper, layer):
    """``project(theta, -Gamma Y^T r)``: each outward component scaled by the smoothstep of
    its distance to the bound over the layer (:func:`~drake_rbfn.systems.slotine_li.project`)."""
    na, p = Y.shape
    out = np.empty(p)
    for i in range(p):
        s = 0.0
        for j in range(na):
            s += Y[j, i] * r[j]
        phi = -gamma[i] * s
        if phi > 0:
            out[i] = phi * _smoothstep((upper[i] - theta[i]) / layer[i])
        else:
            out[i] = phi * _smoothstep((theta[i] - lower[i]) / layer[i])
    return out


@_jit
def slotine_li_step(theta, Y, r, gamma, lower, upper, layer, period):
    """The sampled law: ``clip(theta + T rate, lower, upper)`` (forward Euler onto the box)."""
    rate = slotine_li_rate(theta, Y, r, gamma, lower, upper, layer)
    out = np.empty(theta.shape[0])
    for i in range(theta.shape[0]):
        out[i] = min(max(theta[i] + period * rate[i], lower[i]), upper[i])
    return out


# ---------------------------------------------------------------------------- RBFN bank
# The RbfnBank's state is flat, [W (Na M), c (Na L d), sigma (Na L)], as in
# drake_rbfn.systems.rbfn_bank; the index arrays below are the block's (built once there):
# input_of_c (the input x_ik of each centre coordinate, inputs stacked as k Na + i),
# gauss_of_w (where the Gaussian units' weights are in W), joint_of_w, unit_of_c,
# joint_of_c, joint_of_unit.


@_jit
def rbfn_terms(x, X, input_of_c, nw, nc, d, gauss_of_w, bias):
    """``(x_ik - c_ijk (flat like c), d2 = ||x_i - c_ij||^2 (Na L), R (Na M))`` of state x
    and the (scaled) inputs X: the block's ``_terms`` (sums over the inputs in their order,
    ``R = exp(d2 / (s^2 -2))``, the bias unit's 1 last per joint)."""
    n_c = nc - nw
    diff = np.empty(n_c)
    for k in range(n_c):
        diff[k] = X[input_of_c[k]] - x[nw + k]
    n_u = n_c // d
    d2 = np.empty(n_u)
    for u in range(n_u):
        acc = diff[u * d] * diff[u * d]
        for k in range(1, d):
            acc = acc + diff[u * d + k] * diff[u * d + k]
        d2[u] = acc
    if bias:
        R = np.ones(nw)
    else:
        R = np.empty(nw)
    for u in range(n_u):
        s = x[nc + u]
        value = np.exp(d2[u] / (s * s * -2.0))
        if bias:
            R[gauss_of_w[u]] = value
        else:
            R[u] = value
    return diff, d2, R


@_jit
def rbfn_output(x, R, na):
    """``y_i = sum_j w_ij R_ij`` (Na)."""
    m = R.shape[0] // na
    y = np.zeros(na)
    for i in range(na):
        acc = 0.0
        for j in range(m):
            acc += R[i * m + j] * x[i * m + j]
        y[i] = acc
    return y


@_jit
def _one_minus_ramp(s):
    s = min(max(s, 0.0), 1.0)
    return 1.0 - s * s * (3.0 - 2.0 * s)


@_jit
def rbfn_rate(x, diff, d2, R, r, nw, nc, d, gradient, tune, bias, minus_rate,
              joint_of_entry, joint_of_w, g1, gauss_of_w, unit_of_c, joint_of_c, joint_of_unit,
              neg_g1_w, neg_g2_c, neg_g3_u, leakage, c0, s0, ball, box_upper, box_lower,
              box_width):
    """The adaptation law's rate (the block's ``_law``): the paper's (30)-(32) or the
    gradient law, then the projection (``ball`` = (weight bound, layer width): +inf for none;
    the box arrays empty for none)."""
    n = x.shape[0]
    out = np.empty(n)
    abs_r = np.abs(r)
    if not gradient:
        for k in range(n):
            out[k] = minus_rate[k] * abs_r[joint_of_entry[k]] * x[k]
        for k in range(R.shape[0]):
            out[k] -= R[k] * (g1[joint_of_w[k]] * r[joint_of_w[k]])
    else:
        n_u = nc - nw
        n_u //= d
        psi_gauss = np.empty(n_u)
        dR_dc = np.empty(nc - nw)
        dR_ds = np.empty(n_u)
        Rg = np.empty(n_u)
        for u in range(n_u):
            s = x[nc + u]
            inv_s2 = 1.0 / (s * s)
            Rg[u] = np.exp(-0.5 * d2[u] * inv_s2)
            if tune:
                for k in range(d):
                    dR_dc[u * d + k] = (Rg[u] * inv_s2) * diff[u * d + k]
                dR_ds[u] = Rg[u] * d2[u] * inv_s2 / s
                acc = dR_dc[u * d] * x[nw + u * d]
                for k in range(1, d):
                    acc = acc + dR_dc[u * d + k] * x[nw + u * d + k]
                psi_gauss[u] = Rg[u] - acc - dR_ds[u] * s
            else:
                psi_gauss[u] = Rg[u]
        if bias:
            psi_w = np.ones(nw)
            for u in range(n_u):
                psi_w[gauss_of_w[u]] = psi_gauss[u]
        else:
            psi_w = psi_gauss
        kw, kc, ks = leakage[0], leakage[1], leakage[2]
        for k in range(nw):
            i = joint_of_w[k]
            t = psi_w[k] * r[i]
            t += (kw * abs_r[i]) * x[k]
            out[k] = neg_g1_w[k] * t
        if not tune:
            for k in range(nw, n):
                out[k] = 0.0
        else:
            for u in range(n_u):
                w = x[gauss_of_w[u]] if bias else x[u]
                wr = w * r[joint_of_unit[u]]
                for k in range(d):
                    kk = u * d + k
                    t = wr * dR_dc[kk]
                    t += (kc * abs_r[joint_of_c[kk]]) * (x[nw + kk] - c0[kk])
                    out[nw + kk] = neg_g2_c[kk] * t
                t = wr * dR_ds[u]
                t += (ks * abs_r[joint_of_unit[u]]) * (x[nc + u] - s0[u])
                out[nc + u] = neg_g3_u[u] * t
    _rbfn_project(x, out, nw, tune, ball, box_upper, box_lower, box_width, r.shape[0])
    return out


@_jit
def _rbfn_project(x, out, nw, tune, ball, box_upper, box_lower, box_width, na):
    """The block's ``_project_in_place``: the weights' ball, then the box of c and sigma."""
    bound, width = ball[0], ball[1]
    if np.isfinite(bound):
        inner = bound - width
        m = nw // na
        for i in range(na):
            norm2 = 0.0
            for j in range(m):
                norm2 += x[i * m + j] * x[i * m + j]
            norm = np.sqrt(norm2)
            if norm <= inner:
                continue
            radial = 0.0
            for j in range(m):
                radial += x[i * m + j] * out[i * m + j]
            if not radial > 0:
                continue
            s = min(max((norm - inner) / width, 0.0), 1.0)
            lam = s * s * (3.0 - 2.0 * s)
            factor = lam * radial / (norm2 if norm2 > 0 else 1.0)
            for j in range(m):
                out[i * m + j] -= factor * x[i * m + j]
    if box_upper.shape[0] == 0 or not tune:
        return
    for k in range(box_upper.shape[0]):
        theta, dtheta = x[nw + k], out[nw + k]
        if dtheta > 0 and theta - box_upper[k] > 0:
            out[nw + k] = dtheta * _one_minus_ramp((theta - box_upper[k]) / box_width[k])
        elif dtheta < 0 and box_lower[k] - theta > 0:
            out[nw + k] = dtheta * _one_minus_ramp((box_lower[k] - theta) / box_width[k])
