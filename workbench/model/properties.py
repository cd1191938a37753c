"""Structural properties of the symbolic model, checked with evidence.

Each check returns a :class:`PropertyCheck` whose verdict is computed:

* ``exact`` -- the residual expression is a structural zero in CasADi's SX
  graph after simplification (every entry is the constant 0);
* ``sampled`` -- the residual evaluated at seeded random states on the
  configuration manifold, with the largest value found and the tolerance.

A violation found by sampling is re-evaluated at that point by a fresh call
before it is reported as the counterexample.

Properties (numbered like the equations of the textbook forms they check, and the standard ones):

* ``M-spd`` -- ``M(q) = M(q)^T > 0``;
* ``(3.21)`` -- ``Mdot - 2C`` skew-symmetric;
* ``(3.22)`` -- ``v^T (Mdot/2 - C) v = 0``;
* ``(3.23)`` -- ``C(q, x) k = C(q, k) x``;
* ``(3.24)`` -- ``C(q, x + a k) = C(q, x) + a C(q, k)``;
* ``Mdot=C+C^T`` -- the Christoffel form's symmetric part;
* ``tau-linear-pi`` -- ``tau`` linear in the inertial parameters;
* ``Y-pi=RNEA`` -- ``Y(q, v, a) pi`` equal to Pinocchio's ``rnea``.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import casadi as ca
import numpy as np

__all__ = ["PropertyCheck", "check_properties", "PROPERTY_IDS"]

PROPERTY_IDS = (
    "M-spd",
    "(3.21)",
    "(3.22)",
    "(3.23)",
    "(3.24)",
    "Mdot=C+C^T",
    "tau-linear-pi",
    "Y-pi=RNEA",
)


@dataclass
class PropertyCheck:
    """A computed verdict on one structural property."""

    id: str
    statement: str
    verdict: str  # "holds" | "fails" | "inconclusive"
    method: str
    evidence: dict = field(default_factory=dict)
    counterexample: dict | None = None

    def as_dict(self):
        return asdict(self)

    def one_line(self):
        ev = self.evidence
        if self.method == "exact":
            return "exact: residual is a structural zero"
        parts = [f"{ev.get('samples', '?')} samples (seed {ev.get('seed')})", f"max residual {ev.get('max_residual', float('nan')):.2e}"]
        if "min_eigenvalue" in ev:
            parts.append(f"min eig {ev['min_eigenvalue']:.3e}")
        parts.append(f"tol {ev.get('tolerance', float('nan')):.0e}")
        return ", ".join(parts)


def _structural_zero(expr):
    """True when every entry of the SX expression simplifies to the constant 0."""
    e = ca.simplify(ca.SX(expr))
    return all(e[k].is_zero() for k in range(e.numel()))


def _sample_check(pid, statement, fun, args, names, tol, seed, point_of):
    """Evaluate ``fun`` (a residual Function, scalar-per-sample output) on samples."""
    nsamp = args[0].shape[1]
    F = fun.map(nsamp)
    res = np.asarray(F(*args)).reshape(-1, nsamp, order="F")
    per = np.abs(res).max(axis=0)
    k = int(np.argmax(per))
    worst = float(per[k])
    ev = {"samples": nsamp, "seed": seed, "max_residual": worst, "tolerance": tol, "domain": "q on the manifold (pin.integrate of U(-pi, pi)), v ~ U(-2, 2), a ~ U(-5, 5)"}
    if worst <= tol:
        return PropertyCheck(pid, statement, "holds", "sampled", ev)
    # re-evaluate the worst point directly before reporting it
    point = [a[:, k] for a in args]
    again = float(np.abs(np.asarray(fun(*point))).max())
    ev["re_evaluated_residual"] = again
    cex = {"point": point_of(point), "lhs": again, "rhs": 0.0}
    verdict = "fails" if again > tol else "inconclusive"
    return PropertyCheck(pid, statement, verdict, "sampled", ev, cex)


def check_properties(robot, sym=None, *, samples=200, seed=20150402, rtol=1e-10):
    """Run every property check on ``robot``; return a list of :class:`PropertyCheck`."""
    import pinocchio as pin

    from .regressor import random_states

    sym = sym or robot.symbolic()
    nq, nv = sym.nq, sym.nv
    rng = np.random.default_rng(seed)
    Q, V, A = random_states(robot, samples, seed)
    K = rng.uniform(-2, 2, (nv, samples))
    AL = rng.uniform(-3, 3, (1, samples))
    q = ca.SX.sym("q", nq)
    x = ca.SX.sym("x", nv)
    k = ca.SX.sym("k", nv)
    al = ca.SX.sym("a")
    Mq = sym.M(q)
    scale = max(1.0, float(np.abs(np.asarray(sym.M(Q[:, 0]))).max()))
    tol = rtol * scale * 10

    def pt(names):
        def f(point):
            return {n: np.asarray(p).ravel().tolist() for n, p in zip(names, point)}

        return f

    out = []

    # M symmetric positive definite
    Mflat = np.asarray(sym.M.map(samples)(Q))  # nv x (nv * samples)
    Ms = [Mflat[:, i * nv:(i + 1) * nv] for i in range(samples)]
    asym = float(max(np.abs(Mi - Mi.T).max() for Mi in Ms))
    eigs = [np.linalg.eigvalsh(Mi).min() for Mi in Ms]
    imin = int(np.argmin(eigs))
    ev = {"samples": samples, "seed": seed, "max_residual": asym, "min_eigenvalue": float(eigs[imin]), "tolerance": tol,
          "domain": "q on the manifold (pin.integrate of U(-pi, pi))"}
    exact_sym = _structural_zero(Mq - Mq.T)
    if asym <= tol and eigs[imin] > 0:
        out.append(PropertyCheck("M-spd", "M(q) = M(q)^T > 0", "holds", "sampled" + (" (symmetry exact)" if exact_sym else ""), ev))
    else:
        Mi = np.asarray(sym.M(Q[:, imin]))
        lam = float(np.linalg.eigvalsh((Mi + Mi.T) / 2).min())
        ev["re_evaluated_min_eigenvalue"] = lam
        cex = {"point": {"q": Q[:, imin].tolist()}, "lhs": lam, "rhs": 0.0}
        out.append(PropertyCheck("M-spd", "M(q) = M(q)^T > 0", "fails" if lam <= 0 or asym > tol else "inconclusive", "sampled", ev, cex))

    def add(pid, statement, expr, ins, names, args):
        if _structural_zero(expr):
            out.append(PropertyCheck(pid, statement, "holds", "exact", {"domain": "all states (symbolic)"}))
            return
        fun = ca.Function("residual", ins, [ca.vec(expr)], names, ["residual"])
        out.append(_sample_check(pid, statement, fun, args, names, tol, seed, pt(names)))

    N = sym.Mdot(q, x) - 2 * sym.C(q, x)
    add("(3.21)", "(Mdot - 2C)^T = -(Mdot - 2C)", N + N.T, [q, x], ["q", "qd"], [Q, V])
    add("(3.22)", "x^T (Mdot/2 - C) x = 0", ca.mtimes([x.T, sym.Mdot(q, x) / 2 - sym.C(q, x), x]), [q, x], ["q", "qd"], [Q, V])
    add("(3.23)", "C(q, x) k = C(q, k) x", ca.mtimes(sym.C(q, x), k) - ca.mtimes(sym.C(q, k), x), [q, x, k], ["q", "x", "k"], [Q, V, K])
    add("(3.24)", "C(q, x + a k) = C(q, x) + a C(q, k)", sym.C(q, x + al * k) - sym.C(q, x) - al * sym.C(q, k), [q, x, k, al], ["q", "x", "k", "a"], [Q, V, K, AL])
    add("Mdot=C+C^T", "Mdot(q, x) = C(q, x) + C(q, x)^T", sym.Mdot(q, x) - sym.C(q, x) - sym.C(q, x).T, [q, x], ["q", "qd"], [Q, V])

    # tau linear in pi: tau(pi1 + s pi2) = tau(pi1) + s tau(pi2), sampled with random pi
    symi = robot.symbolic("inertial")
    v = ca.SX.sym("v", nv)
    a = ca.SX.sym("a", nv)
    p1 = ca.SX.sym("pi1", sym.nrigid)
    p2 = ca.SX.sym("pi2", sym.nrigid)
    s = ca.SX.sym("s")
    lin = symi.tau(q, v, a, p1 + s * p2) - symi.tau(q, v, a, p1) - s * symi.tau(q, v, a, p2)
    P1 = rng.uniform(-1, 1, (sym.nrigid, samples))
    P2 = rng.uniform(-1, 1, (sym.nrigid, samples))
    S_ = rng.uniform(-2, 2, (1, samples))
    add("tau-linear-pi", "tau(pi1 + s pi2) = tau(pi1) + s tau(pi2)", lin, [q, v, a, p1, p2, s], ["q", "qd", "qdd", "pi1", "pi2", "s"], [Q, V, A, P1, P2, S_])

    # Y pi = RNEA (Pinocchio, an independent route; armature included, friction added: workbench.model.drive)
    model = robot.model
    data = model.createData()
    worst, kw = 0.0, 0
    pi = sym.pi
    drive = robot.drive
    for i in range(samples):
        r = np.asarray(sym.Y(Q[:, i], V[:, i], A[:, i])) @ pi - pin.rnea(model, data, Q[:, i], V[:, i], A[:, i])
        if drive.has_friction:
            r = r - drive.friction(V[:, i])
        e = float(np.abs(r).max())
        if e > worst:
            worst, kw = e, i
    tref = max(1.0, float(np.abs(pin.rnea(model, data, Q[:, kw], V[:, kw], A[:, kw])).max()))
    ev = {"samples": samples, "seed": seed, "max_residual": worst, "tolerance": rtol * tref * 10, "oracle": "pinocchio.rnea",
          "domain": "q on the manifold, v ~ U(-2, 2), a ~ U(-5, 5)"}
    if worst <= ev["tolerance"]:
        out.append(PropertyCheck("Y-pi=RNEA", "Y(q, qd, qdd) pi = RNEA(q, qd, qdd)", "holds", "sampled", ev))
    else:
        out.append(PropertyCheck("Y-pi=RNEA", "Y(q, qd, qdd) pi = RNEA(q, qd, qdd)", "fails", "sampled", ev,
                                 {"point": {"q": Q[:, kw].tolist(), "qd": V[:, kw].tolist(), "qdd": A[:, kw].tolist()}, "lhs": worst, "rhs": 0.0}))
    return out
