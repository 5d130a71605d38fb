"""QP (13) on a 2-D double integrator x = [px, py, vx, vy], u = [ax, ay], with a disc
obstacle p = [cx, cy, r] given at run time: one step Function with the layout of
docs/architecture.md, plus what the export needs to know about it."""

import casadi as ca

t, x, u_nom = ca.SX.sym("t"), ca.SX.sym("x", 4), ca.SX.sym("u_nom", 2)
lower, upper = ca.SX.sym("lower", 2), ca.SX.sym("upper", 2)
lower_rate, upper_rate = ca.SX.sym("lower_rate", 2), ca.SX.sym("upper_rate", 2)
p, s = ca.SX.sym("p", 3), ca.SX.sym("s", 0)

d, v = x[:2] - p[:2], x[2:]
b = ca.dot(d, d) - p[2] ** 2  # b >= 0 outside the disc
b_dot = 2 * ca.dot(d, v)
k1, k2 = 3.0, 2.0  # alpha_1(s) = k1 s, alpha_2(s) = k2 s
a = 2 * d  # the HOCBF row a u >= c
c = -(2 * ca.dot(v, v) + k1 * b_dot + k2 * (b_dot + k1 * b))
finite = ca.SX(1.0)
for e in ca.vertsplit(ca.vertcat(a, c, u_nom)):
    finite = finite * (ca.fabs(e) < ca.inf)

step = ca.Function(
    "disc_step",
    [t, x, u_nom, lower, upper, lower_rate, upper_rate, p, s],
    [
        ca.SX.eye(2),  # H
        -u_nom,  # f: min 1/2 |u - u_nom|^2
        a,  # At (nz = 2, k = 1)
        ca.vertcat(lower, c),  # blower = [box; c]
        ca.vertcat(upper, ca.inf),  # bupper
        ca.SX(1.0),  # mode: always solve
        ca.fmin(ca.fmax(u_nom, lower), upper),  # u_pass
        ca.vertcat(0.0, finite),  # flags: [overlap, finite]
        ca.vertcat(b, b_dot + k1 * b),  # diag: b, psi_1
    ],
)

FILTER = {
    "step_function": step,
    "n_states": 4,
    "n_controls": 2,
    "n_params": 3,
    "lower": [-2.0, -2.0],
    "upper": [2.0, 2.0],
    "diag_names": {"b": slice(0, 1), "psi1": slice(1, 2)},
}
