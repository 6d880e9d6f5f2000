#!/usr/bin/env python3
"""Writes the standard-problem instance files (docs/instance-format.md, "Standard problems
(version 2)") of benches/peer/standard/: the hanging chain of the acados, HPIPM and FATROP
papers and acados's pendulum on a cart, as cold starts (no `initial_guess`).

    python3 benches/peer/make_standard.py [--out benches/peer/standard]

The chain's reference is its rest state with the last mass held at (6 L M, 0, 0), found by
Newton's method on the static force balance; its initial state is five shooting intervals
of u = (-1, 1, 1) from rest, integrated with the RK4 of the format (rk4_steps substeps of
h = dt / rk4_steps, input held), as acados's examples/acados_python/chain_mass does.
numpy only; nothing is shared with the Rust crates or with ipopt_peer.py.
"""

import argparse
import json
import math
import pathlib

import numpy as np

FORMAT = "dmpc-ocp-instance"
VERSION = 2

# ---------------------------------------------------------------------------------------
# Hanging chain

CHAIN = {
    "mass_kg": 0.033,
    "spring_constant": 1.0,
    "rest_length_m": 0.033,
    "gravity": 9.81,
    "wall_y_m": -0.05,
    "max_input": 1.0,
}
CHAIN_DT, CHAIN_RK4 = 0.2, 2
CHAIN_U_PERTURB = np.array([-1.0, 1.0, 1.0])
CHAIN_PERTURB_INTERVALS = 5


def spring_forces(p, d_spring, rest):
    """F_i = D (1 - L / |p_i - p_{i-1}|) (p_i - p_{i-1}), i = 1..M, with p_0 = 0.
    p: (M, 3) positions p_1..p_M; returns (M, 3)."""
    prev = np.vstack([np.zeros(3), p[:-1]])
    d = p - prev
    n = np.linalg.norm(d, axis=1, keepdims=True)
    return d_spring * (1.0 - rest / n) * d


def chain_xdot(x, u, masses, c):
    """x = [p_1..p_M, v_1..v_{M-1}], u = velocity of p_M."""
    m = masses
    p = x[: 3 * m].reshape(m, 3)
    v = x[3 * m:].reshape(m - 1, 3)
    f = spring_forces(p, c["spring_constant"], c["rest_length_m"])
    acc = (f[1:] - f[:-1]) / c["mass_kg"] - np.array([0.0, 0.0, c["gravity"]])
    return np.concatenate([v.ravel(), u, acc.ravel()])


def rk4_interval(f, x, u, dt, steps):
    h = dt / steps
    for _ in range(steps):
        k1 = f(x, u)
        k2 = f(x + h / 2 * k1, u)
        k3 = f(x + h / 2 * k2, u)
        k4 = f(x + h * k3, u)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def balance_residual(p_free, p_end, c):
    """(F_{j+1} - F_j) / m - [0, 0, g] for j = 1..M-1, as a flat 3(M-1) vector."""
    p = np.vstack([p_free.reshape(-1, 3), p_end])
    f = spring_forces(p, c["spring_constant"], c["rest_length_m"])
    return ((f[1:] - f[:-1]) / c["mass_kg"] - np.array([0.0, 0.0, c["gravity"]])).ravel()


def balance_jacobian(p_free, p_end, c):
    """Analytic Jacobian of balance_residual w.r.t. the free positions."""
    p = np.vstack([p_free.reshape(-1, 3), p_end])
    m = len(p)
    prev = np.vstack([np.zeros(3), p[:-1]])
    d = p - prev
    big_d, rest = c["spring_constant"], c["rest_length_m"]
    # dF_i/dd_i = D ((1 - L/|d|) I + L d d^T / |d|^3)
    blocks = []
    for i in range(m):
        n = np.linalg.norm(d[i])
        blocks.append(big_d * ((1 - rest / n) * np.eye(3) + rest * np.outer(d[i], d[i]) / n**3))
    nf = m - 1
    jac = np.zeros((3 * nf, 3 * nf))
    # residual_j = (F_{j+1} - F_j) / mass, j = 1..M-1 (0-based r = j - 1)
    # F_i depends on p_i (+A_i) and p_{i-1} (-A_i); p_M and p_0 are fixed.
    for r in range(nf):
        j = r + 1  # the mass index, 1-based
        # F_{j+1}: d_{j+1} = p_{j+1} - p_j -> d/dp_j = -A_{j+1}, d/dp_{j+1} = +A_{j+1}
        a_next = blocks[j]  # blocks is 0-based: F_{j+1} is blocks[j]
        a_this = blocks[j - 1]  # F_j
        sl = slice(3 * r, 3 * r + 3)
        jac[sl, sl] += -a_next - a_this
        if r + 1 < nf:
            jac[sl, 3 * (r + 1):3 * (r + 1) + 3] += a_next
        if r > 0:
            jac[sl, 3 * (r - 1):3 * (r - 1) + 3] += a_this
    return jac / c["mass_kg"]


def chain_rest(masses, c):
    """The rest state with p_M held at (6 L M, 0, 0): positions by Newton's method."""
    p_end = np.array([6.0 * c["rest_length_m"] * masses, 0.0, 0.0])
    # evenly spaced on the line from the anchor (origin) to p_M
    p_free = np.concatenate([p_end * j / masses for j in range(1, masses)])
    for _ in range(100):
        res = balance_residual(p_free, p_end, c)
        if np.max(np.abs(res)) < 1e-13:
            break
        step = np.linalg.solve(balance_jacobian(p_free, p_end, c), -res)
        p_free = p_free + step
    res = balance_residual(p_free, p_end, c)
    assert np.max(np.abs(res)) < 1e-12, f"M={masses}: force balance residual {np.max(np.abs(res))}"
    # cross-check the analytic Jacobian with central differences once
    eps = 1e-6
    fd = np.column_stack([
        (balance_residual(p_free + eps * e, p_end, c) - balance_residual(p_free - eps * e, p_end, c))
        / (2 * eps) for e in np.eye(len(p_free))])
    jac = balance_jacobian(p_free, p_end, c)
    assert np.max(np.abs(fd - jac)) < 1e-5 * max(1.0, np.max(np.abs(jac))), "Jacobian check"
    x = np.concatenate([p_free, p_end, np.zeros(3 * (masses - 1))])
    return x, float(np.max(np.abs(res)))


def chain_instance(masses, horizon):
    c = CHAIN
    x_ref, res = chain_rest(masses, c)
    nx = 6 * (masses - 1) + 3
    assert x_ref.size == nx
    # the rest state is an equilibrium of the ODE with u = 0 too
    assert np.max(np.abs(chain_xdot(x_ref, np.zeros(3), masses, c))) < 1e-12
    x0 = x_ref.copy()
    for _ in range(CHAIN_PERTURB_INTERVALS):
        x0 = rk4_interval(lambda x, u: chain_xdot(x, u, masses, c), x0, CHAIN_U_PERTURB,
                          CHAIN_DT, CHAIN_RK4)
    ys = x0[1:3 * masses:3]
    assert np.all(ys >= c["wall_y_m"]), f"M={masses}: x0 violates the wall: y = {ys}"
    q = np.ones(nx)
    q[3 * (masses - 1):3 * (masses - 1) + 3] = float(masses)
    problem = {
        "type": "hanging-chain",
        "masses": masses,
        **c,
        "x_ref": x_ref.tolist(),
        "q": q.tolist(),
        "r": [0.01, 0.01, 0.01],
    }
    note = (f"hanging chain, M = {masses} free masses (acados chain_mass n_mass = {masses + 1}), "
            f"N = {horizon}; x_ref: rest with p_M at (6 L M, 0, 0) by Newton on the force "
            f"balance (residual {res:.1e} m/s^2); x0: {CHAIN_PERTURB_INTERVALS} intervals of "
            f"u = (-1, 1, 1) from rest, RK4 with {CHAIN_RK4} steps per interval")
    inst = {
        "format": FORMAT,
        "version": VERSION,
        "problem": problem,
        "source": {"note": note},
        "horizon": horizon,
        "dt_secs": CHAIN_DT,
        "rk4_steps": CHAIN_RK4,
        "x0": x0.tolist(),
    }
    return inst, x0, res


# ---------------------------------------------------------------------------------------
# Pendulum on a cart

PENDULUM = {
    "cart_mass_kg": 1.0,
    "pole_mass_kg": 0.1,
    "length_m": 0.8,
    "gravity": 9.81,
    "max_force_n": 80.0,
    "x_ref": [0.0, 0.0, 0.0, 0.0],
    "q": [1000.0, 1000.0, 0.01, 0.01],
    "r": [0.01],
}


def pendulum_instance(what, x0, horizon, dt):
    note = (f"pendulum on a cart (acados getting_started), {what} from x0 = {x0}, "
            f"N = {horizon}, dt = {dt} s ({horizon * dt:g} s horizon)")
    return {
        "format": FORMAT,
        "version": VERSION,
        "problem": {"type": "pendulum-on-cart", **PENDULUM},
        "source": {"note": note},
        "horizon": horizon,
        "dt_secs": dt,
        "rk4_steps": 1,
        "x0": [float(v) for v in x0],
    }


# ---------------------------------------------------------------------------------------
# Writing: floats as repr (full precision), arrays of numbers on one line


def dump(v, indent=0):
    pad = "  " * indent
    if isinstance(v, dict):
        items = [f'{pad}  {json.dumps(k)}: {dump(val, indent + 1)}' for k, val in v.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(v, list):
        if all(isinstance(e, (int, float)) and not isinstance(e, bool) for e in v):
            return "[" + ", ".join(dump(e) for e in v) + "]"
        items = [f"{pad}  {dump(e, indent + 1)}" for e in v]
        return "[\n" + ",\n".join(items) + "\n" + pad + "]"
    if isinstance(v, float):
        assert math.isfinite(v)
        return repr(v)
    return json.dumps(v)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    here = pathlib.Path(__file__).resolve().parent
    ap.add_argument("--out", default=str(here / "standard"), help="output directory")
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    for masses in (3, 4, 5, 6):
        for horizon in (20, 50):
            inst, x0, res = chain_instance(masses, horizon)
            files[f"chain-m{masses}-n{horizon}.json"] = inst
            if horizon == 20:
                print(f"chain M={masses}: rest residual {res:.2e}, "
                      f"min y of p_1..p_M in x0 {min(x0[1:3 * masses:3]):+.6f} "
                      f"(wall {CHAIN['wall_y_m']})")
                print(f"  x0 = {x0.tolist()}")
    for horizon, dt in ((20, 0.05), (50, 0.02)):
        files[f"pendulum-swingup-n{horizon}.json"] = pendulum_instance(
            "swing-up", [0.0, math.pi, 0.0, 0.0], horizon, dt)
        files[f"pendulum-stabilise-n{horizon}.json"] = pendulum_instance(
            "stabilisation", [0.2, 0.4, 0.0, -0.5], horizon, dt)
    for name, inst in files.items():
        text = dump(inst) + "\n"
        assert json.loads(text) == inst
        (out / name).write_text(text)
    print(f"wrote {len(files)} files to {out}")


if __name__ == "__main__":
    main()
