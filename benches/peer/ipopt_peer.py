#!/usr/bin/env python3
"""The peer of MODEL.md §12: rebuild each OCP instance file (MODEL.md §10, docs/instance-format.md)
with an independent CasADi model and solve it with IPOPT (exact Hessian, tol 1e-8, MUMPS,
from the instance's initial guess).

Nothing here is generated from or shares code with the Rust crates: the vehicle models,
RK4, costs, bounds, the landing function and the tilt maps (the prescribed wave and the GP
posterior mean and latent variance, with its kernel tree) are written again from the
formulas of MODEL.md §2-5.

Standard problems (`"version": 2` with a `problem` field: the hanging chain and the
pendulum on a cart of docs/instance-format.md) are rebuilt the same way from that
document's formulas: RK4 with `rk4_steps` substeps per interval, the dynamics, the cost
J = sum_{k<N} (|x_k - x_ref|^2_q + |u_k|^2_r) + |x_N - x_ref|^2_q and the hard bounds.

    python3 benches/peer/ipopt_peer.py benches/peer/instances -o benches/peer/ipopt-results.json
    python3 benches/peer/ipopt_peer.py benches/peer/standard -o benches/peer/ipopt-results-standard.json

writes, per instance file name: objective, iterations, status, median wall time over
--repeat solves, number of variables, the goal IPOPT found (empty for standard problems)
and the first input. Several directories or files may be given; names must not clash.
"""

import argparse
import json
import math
import pathlib
import statistics
import sys
import time

import casadi as ca
import numpy as np

FORMAT = "dmpc-ocp-instance"
VERSION = 1
VERSION_STANDARD = 2  # adds `problem` (standard problems); agent files may carry it too
BRANCH_SWITCH_M = 0.16  # MODEL.md §5: the landing function switches branch at e = 0.16 m


# ---------------------------------------------------------------------------------------
# Tilt maps (MODEL.md §3, §4)


class OracleWave:
    """theta = A (qx + b) sin(pi (T0 + t + qx)) deg, f_w = (pi theta / 180)^2 rad^2."""

    def __init__(self, spec):
        self.a = spec["amplitude_deg"]
        self.b = spec["offset_m"]
        self.t0 = spec["phase_secs"]
        self.period = spec["period_secs"]

    def mean(self, q, t):
        theta = self.a * (q[0] + self.b) * ca.sin(math.pi * (self.t0 + t + q[0]))
        return (math.pi / 180.0 * theta) ** 2

    def variance(self, q, t):
        return 0.0


def kernel_eval(k, a, b):
    """k(a, b) for one kernel tree node; a may be symbolic, b numeric (numpy)."""
    typ = k["type"]
    if typ == "constant":
        return k["value"]
    if typ in ("squared_exponential", "matern32", "matern52"):
        dims = k.get("dims") or list(range(len(k["length_scales"])))
        r2 = 0
        for ell, j in zip(k["length_scales"], dims):
            r2 = r2 + ((a[j] - b[j]) / ell) ** 2
        if typ == "squared_exponential":
            return ca.exp(-0.5 * r2) if isinstance(r2, ca.MX | ca.SX) else math.exp(-0.5 * r2)
        r = ca.sqrt(r2) if isinstance(r2, ca.MX | ca.SX) else math.sqrt(r2)
        exp = ca.exp if isinstance(r2, ca.MX | ca.SX) else math.exp
        if typ == "matern32":
            s = math.sqrt(3.0) * r
            return (1 + s) * exp(-s)
        s = math.sqrt(5.0) * r
        return (1 + s + 5.0 * r2 / 3.0) * exp(-s)
    if typ == "periodic":
        d = a[k["dim"]] - b[k["dim"]]
        sym = isinstance(d, ca.MX | ca.SX)
        sin = ca.sin if sym else math.sin
        exp = ca.exp if sym else math.exp
        return exp(-2.0 * sin(math.pi * d / k["period"]) ** 2 / k["length_scale"] ** 2)
    if typ == "sum":
        out = 0
        for t in k["terms"]:
            out = out + kernel_eval(t, a, b)
        return out
    if typ == "product":
        out = 1
        for f in k["factors"]:
            out = out * kernel_eval(f, a, b)
        return out
    raise ValueError(f"map.model.kernel: unknown kernel type {typ!r}")


class GpMap:
    """mu(a) = m + k(a, X) alpha, sigma^2(a) = k(a, a) - k(a, X) K^-1 k(X, a),
    K = k(X, X) + (sigma_w^2 + jitter) I, alpha = K^-1 (y - m)."""

    def __init__(self, spec):
        model = spec["model"]
        self.kernel = model["kernel"]
        self.x = np.array(model["inputs"], dtype=float)
        y = np.array(model["targets"], dtype=float)
        self.period = spec["period_secs"]
        self.input_period = model.get("input_period")
        if self.input_period is not None:
            d = self.input_period["dim"]
            self.x[:, d] = np.mod(self.x[:, d], self.input_period["period"])
        n = len(y)
        kxx = np.array([[kernel_eval(self.kernel, self.x[i], self.x[j]) for j in range(n)]
                        for i in range(n)])
        kxx += (model["noise_variance"] + spec["jitter"]) * np.eye(n)
        self.l = np.linalg.cholesky(kxx)
        pm = model["prior_mean"]
        if pm["type"] == "zero":
            m = 0.0
        elif pm["type"] == "data_mean":
            m = float(np.mean(y))
        elif pm["type"] == "constant":
            m = float(pm["value"])
        elif pm["type"] == "fitted_constant":
            ones = np.ones(n)
            kinv_y = self._solve(y)
            kinv_1 = self._solve(ones)
            m = float(ones @ kinv_y / (ones @ kinv_1))
        else:
            raise ValueError(f"map.model.prior_mean: unknown type {pm['type']!r}")
        self.m = m
        self.alpha = self._solve(y - m)
        # sigma^2 = k(a, a) - |L^-1 k(X, a)|^2, with the lower-triangular L^-1 kept sparse.
        self.linv = ca.sparsify(ca.DM(np.tril(np.linalg.inv(self.l))))

    def _solve(self, b):
        z = np.linalg.solve(self.l, b)
        return np.linalg.solve(self.l.T, z)

    def _query(self, q, t):
        if self.input_period is not None:
            t = t % self.input_period["period"]
        return [q[0], q[1], t]

    def _kvec(self, a):
        return ca.vertcat(*[kernel_eval(self.kernel, a, self.x[i]) for i in range(len(self.x))])

    def mean(self, q, t):
        a = self._query(q, t)
        return self.m + ca.dot(self._kvec(a), ca.DM(self.alpha))

    def variance(self, q, t):
        a = self._query(q, t)
        kv = self._kvec(a)
        kaa = kernel_eval(self.kernel, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])  # stationary
        v = ca.mtimes(self.linv, kv)
        return kaa - ca.dot(v, v)


def make_map(spec):
    if spec is None:
        return None
    if spec["type"] == "oracle":
        return OracleWave(spec)
    if spec["type"] == "gp":
        return GpMap(spec)
    raise ValueError(f"map.type: unknown {spec['type']!r}")


# ---------------------------------------------------------------------------------------
# Models (MODEL.md §2) and RK4


def rk4(f, x, u, h):
    k1 = f(x, u)
    k2 = f(x + h / 2 * k1, u)
    k3 = f(x + h / 2 * k2, u)
    k4 = f(x + h * k3, u)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def multirotor_xdot(m):
    g = m["gravity"]
    d = m["drag"]

    def f(x, u):
        phi, theta, thrust = x[6], x[7], u[2]
        return ca.vertcat(
            x[3], x[4], x[5],
            thrust * ca.cos(phi) * ca.sin(theta) - d[0] * x[3],
            -thrust * ca.sin(phi) - d[1] * x[4],
            thrust * ca.cos(phi) * ca.cos(theta) - g - d[2] * x[5],
            (m["gain_roll"] * u[0] - phi) / m["tau_roll_secs"],
            (m["gain_pitch"] * u[1] - theta) / m["tau_pitch_secs"],
        )

    return f


def unicycle_xdot(x, u):
    return ca.vertcat(u[0] * ca.cos(x[2]), u[0] * ca.sin(x[2]), u[1])


def landing_function(e, h_d):
    """MODEL.md §5: 1/(1+exp((e-h_d)/0.15)) for e >= 0.16, 1/(1+exp(-(e-h_d)/0.01)) below."""
    upper = 1 / (1 + ca.exp((e - h_d) / 0.15))
    lower = 1 / (1 + ca.exp(-(e - h_d) / 0.01))
    return ca.if_else(e >= BRANCH_SWITCH_M, upper, lower)


# ---------------------------------------------------------------------------------------
# Standard problems (docs/instance-format.md, "Standard problems (version 2)")


def rk4_interval(f, x, u, dt, steps):
    """One shooting interval: `steps` RK4 steps of h = dt / steps, the input held."""
    h = dt / steps
    for _ in range(steps):
        x = rk4(f, x, u, h)
    return x


def hanging_chain_xdot(p):
    """x = [p_1..p_M, v_1..v_{M-1}], u = velocity of p_M; anchor p_0 = 0,
    F_i = D (1 - L / |p_i - p_{i-1}|) (p_i - p_{i-1}),
    v_j' = (F_{j+1} - F_j) / m - [0, 0, g]."""
    n_m, mass = p["masses"], p["mass_kg"]
    d_spring, rest, g = p["spring_constant"], p["rest_length_m"], p["gravity"]

    def f(x, u):
        pos = [ca.DM.zeros(3)] + [x[3 * i:3 * i + 3] for i in range(n_m)]
        forces = []
        for i in range(1, n_m + 1):
            d = pos[i] - pos[i - 1]
            forces.append(d_spring * (1 - rest / ca.sqrt(ca.sumsqr(d))) * d)
        vel = [x[3 * n_m + 3 * j:3 * n_m + 3 * j + 3] for j in range(n_m - 1)]
        acc = [(forces[j + 1] - forces[j]) / mass - ca.DM([0.0, 0.0, g]) for j in range(n_m - 1)]
        return ca.vertcat(*vel, u, *acc)

    return f


def pendulum_on_cart_xdot(p):
    """x = [s, theta, s', theta'] with theta = 0 upright, u = [F]."""
    mc, m, length, g = p["cart_mass_kg"], p["pole_mass_kg"], p["length_m"], p["gravity"]

    def f(x, u):
        th, om, force = x[1], x[3], u[0]
        c, s = ca.cos(th), ca.sin(th)
        den = mc + m - m * c**2
        return ca.vertcat(
            x[2],
            om,
            (-m * length * s * om**2 + m * g * c * s + force) / den,
            (-m * length * c * s * om**2 + force * c + (mc + m) * g * s) / (length * den),
        )

    return f


def build_standard(inst):
    for k in ("agent", "t0_secs", "t_wave_secs", "multirotor", "platform", "map", "solver"):
        if k in inst:
            raise ValueError(f"{k}: not allowed in a standard problem")
    if inst["version"] != VERSION_STANDARD:
        raise ValueError(f"version: a standard problem needs version {VERSION_STANDARD}")
    p = inst["problem"]
    n, dt, steps = inst["horizon"], inst["dt_secs"], inst["rk4_steps"]
    x0 = np.array(inst["x0"], dtype=float)
    inf = float("inf")
    if p["type"] == "hanging-chain":
        n_m = p["masses"]
        nx, nu = 6 * (n_m - 1) + 3, 3
        f = hanging_chain_xdot(p)
        x_lb, x_ub = np.full(nx, -inf), np.full(nx, inf)
        x_lb[1:3 * n_m:3] = p["wall_y_m"]  # y of p_1..p_M
        u_lb, u_ub = np.full(nu, -p["max_input"]), np.full(nu, p["max_input"])
    elif p["type"] == "pendulum-on-cart":
        nx, nu = 4, 1
        f = pendulum_on_cart_xdot(p)
        x_lb, x_ub = np.full(nx, -inf), np.full(nx, inf)
        u_lb, u_ub = np.array([-p["max_force_n"]]), np.array([p["max_force_n"]])
    else:
        raise ValueError(f"problem.type: unknown {p['type']!r}")
    x_ref, q, r = p["x_ref"], p["q"], p["r"]
    if len(x0) != nx or len(x_ref) != nx or len(q) != nx or len(r) != nu:
        raise ValueError(f"x0, problem.x_ref, problem.q, problem.r: sizes {nx}, {nx}, {nx}, {nu}")

    def state_cost(x):
        return sum(q[i] * (x[i] - x_ref[i]) ** 2 for i in range(nx))

    X = ca.SX.sym("X", nx, n + 1)
    U = ca.SX.sym("U", nu, n)
    J = 0
    cons = []
    for k in range(n):
        # the k = 0 state term is a constant, kept so that both solvers report the same J
        J += state_cost(X[:, k]) + sum(r[i] * U[i, k] ** 2 for i in range(nu))
        cons.append(X[:, k + 1] - rk4_interval(f, X[:, k], U[:, k], dt, steps))
    J += state_cost(X[:, n])
    w_all = ca.vertcat(ca.reshape(X, -1, 1), ca.reshape(U, -1, 1))
    lbw = np.concatenate([np.tile(x_lb, n + 1), np.tile(u_lb, n)]).astype(float)
    ubw = np.concatenate([np.tile(x_ub, n + 1), np.tile(u_ub, n)]).astype(float)
    lbw[:nx] = x0  # x_0 fixed, as for the agents
    ubw[:nx] = x0
    guess = inst.get("initial_guess")
    if guess is not None:
        w0 = np.concatenate([np.array(guess["states"], dtype=float).ravel(),
                             np.array(guess["inputs"], dtype=float).ravel()])
    else:  # the format's cold start: x_k = x_0, u_k = 0, clamped into the bounds
        w0 = np.concatenate([np.tile(x0, n + 1), np.zeros(n * nu)])
        w0 = np.clip(w0, lbw, ubw)
    w0[:nx] = x0
    nlp = {"x": w_all, "f": J, "g": ca.vertcat(*cons)}
    ng = n * nx
    return nlp, w0, lbw, ubw, np.zeros(ng), np.zeros(ng), (nx, nu, 0, n), {}


# ---------------------------------------------------------------------------------------
# The NLP of one instance


def build(inst):
    if inst.get("format") != FORMAT:
        raise ValueError(f"format: expected {FORMAT!r}")
    if inst.get("version") not in (VERSION, VERSION_STANDARD):
        raise ValueError(f"version: this script reads versions {VERSION} and {VERSION_STANDARD}, "
                         f"got {inst.get('version')}")
    if "problem" in inst:
        return build_standard(inst)
    n, dt = inst["horizon"], inst["dt_secs"]
    x0 = np.array(inst["x0"], dtype=float)
    tilt_map = make_map(inst.get("map"))
    info = {}
    inf = float("inf")
    if inst["agent"] == "multirotor":
        s = inst["multirotor"]
        m = s["model"]
        nx, nu, npg = 8, 3, 3
        f = multirotor_xdot(m)
        q, r, w = s["weights"]["q"], s["weights"]["r"], s["weights"]["w"]
        hover = [0.0, 0.0, m["gravity"]]
        vmax, rho = m["max_speed"], s["speed_penalty"]
        a, c = m["max_tilt_rad"], m["max_tilt_cmd_rad"]
        x_lb = [-inf, -inf, -inf, -inf, -inf, -inf, -a, -a]
        x_ub = [inf, inf, inf, inf, inf, inf, a, a]
        u_lb = [-c, -c, m["thrust_range"][0]]
        u_ub = [c, c, m["thrust_range"][1]]
        g_lb, g_ub = s["goal_lb"], s["goal_ub"]
        # The tilt term's weight from the map (MODEL.md §5): lambda_u max(0, sum_k mu).
        c_tilt = 0.0
        if s["landing"] and s["lambda_u"] > 0 and tilt_map is not None:
            total = sum(float(ca.DM(tilt_map.mean(s["platform_goal"],
                                                  inst["t_wave_secs"] + dt * k)))
                        for k in range(1, n + 1))
            c_tilt = s["lambda_u"] * max(0.0, total)
        elif s["landing"]:
            c_tilt = s["tilt_weight"]  # no map in the file: take the parameter as given
        info["tilt_weight_file"] = s["tilt_weight"]
        info["tilt_weight_peer"] = c_tilt

        def tracking(x, goal):
            xg = ca.vertcat(goal, ca.DM.zeros(5))
            cost = 0
            for i in range(nx):
                cost += q[i] * (x[i] - xg[i]) ** 2
            for i in range(3):
                v = x[3 + i]
                cost += rho * (ca.fmax(0, v - vmax) ** 2 + ca.fmax(0, -v - vmax) ** 2)
            return cost

        def stage(k, x, u, goal):
            cost = tracking(x, goal) if k > 0 else 0
            for i in range(nu):
                cost += r[i] * (u[i] - hover[i]) ** 2
            return cost

        target = [s["platform_goal"][0], s["platform_goal"][1], s["coupling_altitude_m"]]

        def glob(goal):
            cost = 0
            for i in range(npg):
                cost += w[i] * (goal[i] - target[i]) ** 2
            if c_tilt != 0.0:
                cost += c_tilt * landing_function(goal[2] - s["deck_height_m"],
                                                  s["holding_height_m"])
            return cost
    elif inst["agent"] == "platform":
        s = inst["platform"]
        m = s["model"]
        nx, nu, npg = 3, 2, 2
        f = unicycle_xdot
        q, r, w = s["weights"]["q"], s["weights"]["r"], s["weights"]["w"]
        arena = m["arena_half_width"]
        x_lb, x_ub = [-arena, -arena, -inf], [arena, arena, inf]
        u_lb = [-m["max_speed"], -m["max_turn_rate"]]
        u_ub = [m["max_speed"], m["max_turn_rate"]]
        g_lb, g_ub = s["goal_lb"], s["goal_ub"]
        lam_w, lam_v, n_w = s["lambda_w"], s["lambda_v"], s["n_w"]

        def stage(k, x, u, goal):
            cost = 0
            if k > 0:
                cost += q[0] * (x[0] - goal[0]) ** 2 + q[1] * (x[1] - goal[1]) ** 2
            return cost + r[0] * u[0] ** 2 + r[1] * u[1] ** 2

        def tracking(x, goal):
            return q[0] * (x[0] - goal[0]) ** 2 + q[1] * (x[1] - goal[1]) ** 2

        gm = s["multirotor_goal"]

        def glob(goal):
            cost = w[0] * (goal[0] - gm[0]) ** 2 + w[1] * (goal[1] - gm[1]) ** 2
            if tilt_map is not None and (lam_w != 0 or lam_v != 0):
                for j in range(n_w):
                    t = tilt_map.period * j / n_w
                    if lam_w != 0:
                        cost += lam_w * tilt_map.mean([goal[0], goal[1]], t)
                    if lam_v != 0:
                        cost += lam_v * tilt_map.variance([goal[0], goal[1]], t)
            return cost
    else:
        raise ValueError(f"agent: unknown {inst['agent']!r}")

    X = ca.SX.sym("X", nx, n + 1)
    U = ca.SX.sym("U", nu, n)
    G = ca.SX.sym("G", npg)
    J = 0
    cons = []
    for k in range(n):
        J += stage(k, X[:, k], U[:, k], G)
        cons.append(X[:, k + 1] - rk4(f, X[:, k], U[:, k], dt))
    J += tracking(X[:, n], G)
    J += glob(G)
    w_all = ca.vertcat(ca.reshape(X, -1, 1), ca.reshape(U, -1, 1), G)
    lbw = np.concatenate([np.tile(x_lb, n + 1), np.tile(u_lb, n), g_lb]).astype(float)
    ubw = np.concatenate([np.tile(x_ub, n + 1), np.tile(u_ub, n), g_ub]).astype(float)
    lbw[:nx] = x0
    ubw[:nx] = x0
    guess = inst.get("initial_guess")
    if guess is not None:
        w0 = np.concatenate([np.array(guess["states"]).ravel(), np.array(guess["inputs"]).ravel(),
                             np.array(guess["goal"])])
    else:  # the cold start of our solver: x_k = x_0, u = 0, goal = 0, clamped into the box
        w0 = np.concatenate([np.tile(x0, n + 1), np.zeros(n * nu + npg)])
        w0 = np.clip(w0, lbw, ubw)
    w0[:nx] = x0
    nlp = {"x": w_all, "f": J, "g": ca.vertcat(*cons)}
    ng = n * nx
    return nlp, w0, lbw, ubw, np.zeros(ng), np.zeros(ng), (nx, nu, npg, n), info


def solve(path, repeat):
    inst = json.loads(pathlib.Path(path).read_text())
    nlp, w0, lbw, ubw, lbg, ubg, (nx, nu, npg, n), info = build(inst)
    opts = {
        "print_time": False,
        "record_time": True,
        "ipopt": {
            "tol": 1e-8,
            "print_level": 0,
            "hessian_approximation": "exact",
            "linear_solver": "mumps",
            "max_iter": 3000,
            # Solve the bounds as written (IPOPT relaxes them by 1e-8 by default, which
            # moves a goal at the arena's edge and the objective by ~1e-8 relative).
            "bound_relax_factor": 0.0,
            "sb": "yes",
        },
    }
    solver = ca.nlpsol("peer", "ipopt", nlp, opts)
    times, walls = [], []
    sol = None
    for _ in range(max(1, repeat)):
        t = time.perf_counter()
        sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
        times.append(time.perf_counter() - t)
        walls.append(solver.stats().get("t_wall_total"))
    st = solver.stats()
    wopt = np.array(sol["x"]).ravel()
    goal = wopt[(n + 1) * nx + n * nu:].tolist()  # the last npg (none for standard problems)
    kind = {"problem": inst["problem"]["type"]} if "problem" in inst else {"agent": inst["agent"]}
    return {
        **kind,
        "objective": float(sol["f"]),
        "iterations": int(st["iter_count"]),
        "status": st["return_status"],
        "success": bool(st["success"]),
        "time_median_secs": statistics.median(times),
        # IPOPT's own wall clock inside the call (without CasADi's call overhead).
        "ipopt_wall_median_secs": None if None in walls else statistics.median(walls),
        "n_variables": int(wopt.size),
        "goal": goal,
        "u0": wopt[(n + 1) * nx:(n + 1) * nx + nu].tolist(),
        **info,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("paths", nargs="+", metavar="dir",
                    help="directories of instance files (*.json) or instance files")
    ap.add_argument("-o", "--out", required=True, help="results JSON file")
    ap.add_argument("--repeat", type=int, default=10, help="solves per instance (median time)")
    args = ap.parse_args(argv)
    files = []
    for d in map(pathlib.Path, args.paths):
        found = sorted(d.glob("*.json")) if d.is_dir() else [d]
        if not found:
            sys.exit(f"no *.json instances in {d}")
        files += found
    names = [f.name for f in files]
    clash = sorted({x for x in names if names.count(x) > 1})
    if clash:
        sys.exit(f"results are keyed by file name; given twice: {', '.join(clash)}")
    results = {}
    for f in files:
        r = solve(f, args.repeat)
        results[f.name] = r
        kind = r.get("agent", r.get("problem"))
        print(f"{f.name:48s} {kind:10s} n={r['n_variables']:4d} it={r['iterations']:3d} "
              f"J={r['objective']:.10e} {r['time_median_secs'] * 1e3:7.2f} ms {r['status']}",
              flush=True)
    out = {
        "peer": f"CasADi {ca.__version__} + IPOPT (exact Hessian, MUMPS, tol 1e-8)",
        "repeat": args.repeat,
        "instances": results,
    }
    pathlib.Path(args.out).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
