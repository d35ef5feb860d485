#!/usr/bin/env python3
"""NumPy baseline of the `full` leg model (docs/MODEL.md §2-5), for scripts/numpy_ratio.sh.

Written the way a NumPy user would: every quantity is an array over all samples at once, the
6x6 systems J_x^T phi = w are solved stacked with np.linalg.solve, and there is no Python loop
over samples (only over the six legs' constants where an einsum does the work). `--cond` adds
np.linalg.cond(J_x) per sample (2-norm, by SVD).

Input: a cycle request JSON (harmonic trajectory, `leg_model` "full", no crushing load: the
`crushing` section, if any, is ignored). Output: a small JSON summary (per-leg force extremes,
energies, optionally the worst cond(J_x)) on stdout, with the same names as the service's
`summary` and `energy` sections so that the ratio script can compare them.

Usage: python3 benches/numpy_baseline.py REQUEST.json [--cond]
"""

import argparse
import json
import sys

import numpy as np


def harmonic(traj, t):
    """q, q_dot, q_ddot (N, 6) of q_j = mean_j + sum_k cos[k][j] cos((k+1) w t) + sin[k][j] sin((k+1) w t)."""
    omega = float(traj["omega"])
    mean = np.asarray(traj["mean"], dtype=float)
    cos = np.asarray(traj.get("cos", []), dtype=float).reshape(-1, 6)
    sin = np.asarray(traj.get("sin", []), dtype=float).reshape(-1, 6)
    order = max(len(cos), len(sin))
    cos = np.vstack([cos, np.zeros((order - len(cos), 6))])
    sin = np.vstack([sin, np.zeros((order - len(sin), 6))])
    k_omega = omega * np.arange(1, order + 1)  # (K,)
    phase = np.outer(t, k_omega)  # (N, K)
    c, s = np.cos(phase), np.sin(phase)
    q = mean + c @ cos + s @ sin
    q_dot = c @ (sin * k_omega[:, None]) - s @ (cos * k_omega[:, None])
    q_ddot = -(c @ (cos * k_omega[:, None] ** 2) + s @ (sin * k_omega[:, None] ** 2))
    return q, q_dot, q_ddot


def full_forces(request, want_cond):
    design = request["design"]
    grid = request["time"]
    start, end, step = float(grid["start"]), float(grid["end"]), float(grid["step"])
    count = int(np.floor((end - start) / step + 1e-9)) + 1  # the service's grid, end included
    t = start + np.arange(count) * step
    if "harmonic" not in request["trajectory"]:
        sys.exit("numpy_baseline: only harmonic trajectories")
    if request.get("leg_model", "full") != "full":
        sys.exit("numpy_baseline: only leg_model full")
    q, q_dot, q_ddot = harmonic(request["trajectory"]["harmonic"], t)

    b = np.asarray(design["base_joints"], dtype=float)  # (6, 3)
    a = np.asarray(design["platform_joints"], dtype=float)  # (6, 3)
    mantle, act = design["mantle"], design["actuator"]
    mass = float(mantle["mass"])
    inertia = np.asarray(mantle["inertia"], dtype=float)
    com = np.asarray(mantle.get("com", [0.0, 0.0, 0.0]), dtype=float)
    m1, s1, i1 = float(act["cylinder_mass"]), float(act["cylinder_com"]), float(act.get("cylinder_inertia", 0.0))
    m2, s2, i2 = float(act["piston_mass"]), float(act["piston_com"]), float(act.get("piston_inertia", 0.0))
    g = np.asarray(request.get("gravity", [0.0, 0.0, -9.80665]), dtype=float)

    # Pose: R = Rz(gamma) Ry(beta) Rx(alpha); omega = E q_e_dot, omega_dot = E q_e_ddot + E_dot q_e_dot (§3).
    p, p_dot, p_ddot = q[:, :3], q_dot[:, :3], q_ddot[:, :3]
    al, be, ga = q[:, 3], q[:, 4], q[:, 5]
    be_d, ga_d = q_dot[:, 4], q_dot[:, 5]
    sa, ca, sb, cb, sg, cg = np.sin(al), np.cos(al), np.sin(be), np.cos(be), np.sin(ga), np.cos(ga)
    zero, one = np.zeros_like(t), np.ones_like(t)
    R = np.stack(
        [
            np.stack([cg * cb, cg * sb * sa - sg * ca, cg * sb * ca + sg * sa], -1),
            np.stack([sg * cb, sg * sb * sa + cg * ca, sg * sb * ca - cg * sa], -1),
            np.stack([-sb, cb * sa, cb * ca], -1),
        ],
        -2,
    )
    E = np.stack(
        [np.stack([cg * cb, -sg, zero], -1), np.stack([sg * cb, cg, zero], -1), np.stack([-sb, zero, one], -1)], -2
    )
    E_dot = np.stack(
        [
            np.stack([-sg * cb * ga_d - cg * sb * be_d, -cg * ga_d, zero], -1),
            np.stack([cg * cb * ga_d - sg * sb * be_d, -sg * ga_d, zero], -1),
            np.stack([-cb * be_d, zero, zero], -1),
        ],
        -2,
    )
    w = np.einsum("nij,nj->ni", E, q_dot[:, 3:])
    w_dot = np.einsum("nij,nj->ni", E, q_ddot[:, 3:]) + np.einsum("nij,nj->ni", E_dot, q_dot[:, 3:])

    # Legs (§3): L_i = p + R a_i - b_i, rates, twist Jacobian rows [u_i, R a_i x u_i].
    arm = np.einsum("nij,kj->nki", R, a)  # (N, 6, 3)
    L = p[:, None, :] + arm - b[None]
    l = np.linalg.norm(L, axis=-1)  # (N, 6)
    u = L / l[..., None]
    wk = np.broadcast_to(w[:, None, :], arm.shape)
    wdk = np.broadcast_to(w_dot[:, None, :], arm.shape)
    v = p_dot[:, None, :] + np.cross(wk, arm)
    acc = p_ddot[:, None, :] + np.cross(wdk, arm) + np.cross(wk, np.cross(wk, arm))
    l_dot = np.einsum("nki,nki->nk", u, v)
    l_ddot = np.einsum("nki,nki->nk", u, acc) + (np.einsum("nki,nki->nk", v, v) - l_dot**2) / l
    J = np.concatenate([u, np.cross(arm, u)], axis=-1)  # (N, 6, 6)

    # Leg bodies (§4 full): transverse forces from the moment balance about the base joints.
    inv_l = (1.0 / l)[..., None]
    w_leg = np.cross(u, v) * inv_l
    alpha_leg = (np.cross(u, acc) - 2.0 * l_dot[..., None] * w_leg) * inv_l
    u_dot = np.cross(w_leg, u)
    u_ddot = np.cross(alpha_leg, u) + np.cross(w_leg, u_dot)
    a1 = s1 * u_ddot
    piston_arm = (l - s2)[..., None]
    a2 = l_ddot[..., None] * u + 2.0 * l_dot[..., None] * u_dot + piston_arm * u_ddot
    K = (m1 * s1 * np.cross(u, g - a1) + m2 * piston_arm * np.cross(u, g - a2) - (i1 + i2) * alpha_leg) * inv_l
    f_perp = np.cross(K, u)

    # Mantle Newton-Euler about O1, minus the legs' transverse wrenches; solve J_x^T phi = rhs.
    r_c = R @ com
    a_c = p_ddot + np.cross(w_dot, r_c) + np.cross(w, np.cross(w, r_c))
    I_w = R @ inertia @ np.swapaxes(R, 1, 2)
    inertial = mass * (a_c - g)
    moment = np.einsum("nij,nj->ni", I_w, w_dot) + np.cross(w, np.einsum("nij,nj->ni", I_w, w)) + np.cross(r_c, inertial)
    rhs = np.concatenate([inertial - f_perp.sum(axis=1), moment - np.cross(arm, f_perp).sum(axis=1)], axis=-1)
    phi = np.linalg.solve(np.swapaxes(J, 1, 2), rhs[..., None])[..., 0]
    force = phi + m2 * np.einsum("nki,nki->nk", a2 - g, u)

    # Power and the no-load energies (§5), trapezoid rule on the sample grid.
    power = force * l_dot
    eta = float(request.get("regeneration_efficiency", 0.0))
    motoring = np.trapezoid(np.maximum(power, 0.0).sum(axis=1), t)
    braking = np.trapezoid(np.maximum(-power, 0.0).sum(axis=1), t)
    summary = {
        "samples": int(count),
        "force_min": force.min(axis=0).tolist(),
        "force_max": force.max(axis=0).tolist(),
        "force_peak_abs": float(np.abs(force).max()),
    }
    energy = {
        "no_load_net": float(np.trapezoid(power.sum(axis=1), t)),
        "no_load_motoring": float(motoring),
        "no_load_braking": float(braking),
        "no_load": float(motoring - eta * braking),
    }
    if want_cond:
        summary["jacobian_condition_max"] = float(np.linalg.cond(J).max())
    return {"summary": summary, "energy": energy}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("request", help="cycle request JSON file")
    parser.add_argument("--cond", action="store_true", help="also cond(J_x) per sample (np.linalg.cond)")
    args = parser.parse_args()
    with open(args.request) as f:
        request = json.load(f)
    json.dump(full_forces(request, args.cond), sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
