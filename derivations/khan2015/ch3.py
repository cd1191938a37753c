"""Khan (2015), chapter 3: the 2-DOF arm's model as printed, (3.3)-(3.25).

Every printed equation is written here *as printed* (see
``/work/shared/thesis/EQUATIONS.md``) and compared with the model derived from the URDF:
``wb.load_robot("thesis-arm").symbolic("point-masses")`` (symbolic ``m1, m2, l1, l2, g``,
vertical plane with gravity) and, for (3.4)-(3.7) and (3.12)-(3.19), the horizontal arm
``thesis-arm-horizontal`` (no gravity; (3.5)-(3.7) with ``l1 = l2 = l = 1``). Where a
printed equation fails, a ``-corrected`` claim states what the derivation supports.
Verdicts are computed by the claims engine; nothing here says whether a claim holds.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

import workbench as wb
from workbench.claims import Domain, Identity

PI = np.pi


__all__ = ["claims"]

def _arm(name):
    return wb.load_robot(name).symbolic("point-masses")


def _dom(desc, vel=True, acc=False, fixed_l=None, gravity=True):
    """Domain: q in [-pi, pi]^2, qd in [-3, 3]^2, masses [0.1, 5] kg, lengths [0.1, 2] m."""
    d = Domain(desc)
    s = {"q": d.var("q", 2, -PI, PI)}
    if vel:
        s["qd"] = d.var("qd", 2, -3, 3)
    if acc:
        s["qdd"] = d.var("qdd", 2, -5, 5)
    s["m1"] = d.var("m1", 1, 0.1, 5)
    s["m2"] = d.var("m2", 1, 0.1, 5)
    if fixed_l is None:
        s["l1"] = d.var("l1", 1, 0.1, 2)
        s["l2"] = d.var("l2", 1, 0.1, 2)
    else:
        s["l1"] = d.param("l1", fixed_l)
        s["l2"] = d.param("l2", fixed_l)
    s["g"] = d.var("g", 1, 0, 20) if gravity else d.param("g", 9.8)
    return d, s


def _M_printed(q, m1, m2, l1, l2, lbar_typo=True):
    """(3.3)/(3.9): ``M11 = m1 l1^2 + m2 lbar^2``, ``lbar^2 = l1^2 + l1^2 + 2 l1 l2 c2`` as printed."""
    c2 = ca.cos(q[1])
    lbar2 = (l1**2 + l1**2 if lbar_typo else l1**2 + l2**2) + 2 * l1 * l2 * c2
    M12 = m2 * l2 * (l2 + l1 * c2)
    return ca.blockcat([[m1 * l1**2 + m2 * lbar2, M12], [M12, m2 * l2**2]])


def _h_printed(q, qd, m1, m2, l1, l2, g, trig=ca.cos, gravity=True):
    """(3.4)/(3.20): ``m2 l1 l2 [-(2 qd1 qd2 + qd2^2) cos q2; qd1^2 sin q2]`` (+ gravity in (3.20))."""
    cor = m2 * l1 * l2 * ca.vertcat(-(2 * qd[0] * qd[1] + qd[1] ** 2) * trig(q[1]), qd[0] ** 2 * ca.sin(q[1]))
    if not gravity:
        return cor
    c1, c12 = ca.cos(q[0]), ca.cos(q[0] + q[1])
    grav = ca.vertcat((m1 + m2) * g * l1 * c1 + m2 * g * l2 * c12, m2 * g * l2 * c12)
    return cor + grav


def _Y_printed(q, qd, qdd):
    """(3.7) regressor as printed (``l = 1``)."""
    s2, c2 = ca.sin(q[1]), ca.cos(q[1])
    y12 = 2 * qdd[0] + qdd[1] + 2 * qdd[0] * c2 - 2 * qd[0] * qd[1] * s2 - qd[1] ** 2 * s2 + qdd[1] * c2
    y22 = qdd[0] + qdd[0] * c2 + qdd[1] + qd[0] ** 2 * s2
    return ca.blockcat([[qdd[0], y12], [0, y22]])


def _h_elements(M, q, qd, printed=True):
    """(3.16)-(3.19): the elements ``h_ij`` as printed, with the partials of the URDF's ``M``.

    Reading of the scrambled extraction (numerators, then denominators, in text order):
    h11 = 1/2 (M11,1 qd1 + M11,2 qd2) + 1/2 [(M11,1 - M11,1) qd1 + (M12,1 - M12,2) qd2]
    h12 = 1/2 (M12,1 qd1 + M12,2 qd2) + 1/2 [(M11,2 - M21,1) qd1 + (M12,2 - M22,1) qd2]
    h21 = 1/2 (M21,1 qd1 + M21,2 qd2) + 1/2 [(M21,1 - M11,2) qd1 + (M22,1 - M12,2) qd2]
    h22 = 1/2 (M22,1 qd1 + M22,2 qd2) + 1/2 [(M21,2 - M21,2) qd1 + (M22,2 - M22,2) qd2]
    (``Mij,k = dMij/dqk``). ``printed=False`` uses (3.11) for h11's last term: ``M12,1 - M12,1``.
    """
    d = [ca.jacobian(M[i, j], q) for i in range(2) for j in range(2)]
    D = lambda i, j, k: d[2 * (i - 1) + (j - 1)][k - 1]  # noqa: E731
    v1, v2 = qd[0], qd[1]
    h11 = 0.5 * (D(1, 1, 1) * v1 + D(1, 1, 2) * v2) + 0.5 * (
        (D(1, 1, 1) - D(1, 1, 1)) * v1 + (D(1, 2, 1) - (D(1, 2, 2) if printed else D(1, 2, 1))) * v2
    )
    h12 = 0.5 * (D(1, 2, 1) * v1 + D(1, 2, 2) * v2) + 0.5 * ((D(1, 1, 2) - D(2, 1, 1)) * v1 + (D(1, 2, 2) - D(2, 2, 1)) * v2)
    h21 = 0.5 * (D(2, 1, 1) * v1 + D(2, 1, 2) * v2) + 0.5 * ((D(2, 1, 1) - D(1, 1, 2)) * v1 + (D(2, 2, 1) - D(1, 2, 2)) * v2)
    h22 = 0.5 * (D(2, 2, 1) * v1 + D(2, 2, 2) * v2) + 0.5 * ((D(2, 1, 2) - D(2, 1, 2)) * v1 + (D(2, 2, 2) - D(2, 2, 2)) * v2)
    return h11, h12, h21, h22


def _christoffel_printed(M, q, qd):
    """(3.11) as printed: ``h_ij = 1/2 sum_k dMij/dqk qdk + 1/2 sum_k (dMik/dqj - dMjk/dqi) qdk``."""
    H = ca.SX.zeros(2, 2)
    for i in range(2):
        for j in range(2):
            s = 0
            for k in range(2):
                s += 0.5 * ca.jacobian(M[i, j], q)[k] * qd[k]
                s += 0.5 * (ca.jacobian(M[i, k], q)[j] - ca.jacobian(M[j, k], q)[i]) * qd[k]
            H[i, j] = s
    return H


def claims():
    """The chapter 3 claims, keyed by equation number."""
    out = []
    V, H = _arm("thesis-arm"), _arm("thesis-arm-horizontal")

    # (3.3) / (3.9) inertia matrix --------------------------------------------------
    for eid, name in (("3.3", "(3.3)"), ("3.9", "(3.9)")):
        d, s = _dom("thesis arm, symbolic masses and lengths", vel=False, gravity=False)
        M = V.M(s["q"], s["m1"], s["m2"], s["l1"], s["l2"], s["g"])
        out.append(
            Identity(
                eid,
                f"{name} M = [[m1 l1^2 + m2 lbar^2, m2 l2 (l2 + l1 c2)], [., m2 l2^2]], lbar^2 = l1^2 + l1^2 + 2 l1 l2 c2 == M of the URDF",
                _M_printed(s["q"], s["m1"], s["m2"], s["l1"], s["l2"]),
                M,
                d,
                reading="as printed: lbar^2 = l1^2 + l1^2 + 2 l1 l2 cos q2; the '2' before m1 l1 in the extraction is read as the exponent of l1",
            )
        )
    d, s = _dom("thesis arm, symbolic masses and lengths", vel=False, gravity=False)
    out.append(
        Identity(
            "3.3-corrected",
            "M11 = m1 l1^2 + m2 (l1^2 + l2^2 + 2 l1 l2 c2), M12 = m2 l2 (l2 + l1 c2), M22 = m2 l2^2 == M of the URDF",
            _M_printed(s["q"], s["m1"], s["m2"], s["l1"], s["l2"], lbar_typo=False),
            V.M(s["q"], s["m1"], s["m2"], s["l1"], s["l2"], s["g"]),
            d,
            reading="lbar^2 = l1^2 + l2^2 + 2 l1 l2 cos q2",
        )
    )

    # (3.4) Coriolis / centrifugal vector -------------------------------------------
    for eid, trig, st in (
        ("3.4", ca.cos, "h = m2 l1 l2 [-(2 qd1 qd2 + qd2^2) cos q2; qd1^2 sin q2] == h of the URDF (horizontal arm)"),
        ("3.4-corrected", ca.sin, "h = m2 l1 l2 [-(2 qd1 qd2 + qd2^2) sin q2; qd1^2 sin q2] == h of the URDF (horizontal arm)"),
    ):
        d, s = _dom("horizontal thesis arm (no gravity), symbolic masses and lengths", gravity=False)
        out.append(
            Identity(
                eid,
                st,
                _h_printed(s["q"], s["qd"], s["m1"], s["m2"], s["l1"], s["l2"], s["g"], trig=trig, gravity=False),
                H.h(s["q"], s["qd"], s["m1"], s["m2"], s["l1"], s["l2"], s["g"]),
                d,
                reading="as printed (cos q2 in the first entry)" if trig is ca.cos else "sin q2 in the first entry",
            )
        )

    # (3.5)-(3.7) regressor form, l = 1 ---------------------------------------------
    d, s = _dom("horizontal thesis arm, l1 = l2 = 1", acc=True, fixed_l=1.0, gravity=False)
    tau = H.tau(s["q"], s["qd"], s["qdd"], s["m1"], s["m2"], 1.0, 1.0, 9.8)
    P = ca.vertcat(s["m1"], s["m2"])
    Yd = ca.jacobian(tau, P)
    out.append(
        Identity(
            "3.5",
            "tau = Y(q, qd, qdd) P: the URDF's tau is linear in P = [m1 l^2, m2 l^2] (Y = dtau/dP)",
            ca.mtimes(Yd, P),
            tau,
            d,
            reading="l1 = l2 = l = 1, horizontal plane; Y is the engine's dtau/dP",
        )
    )
    d, s = _dom("horizontal thesis arm, l1 = l2 = l symbolic", acc=True, gravity=False)
    l = d.var("l", 1, 0.1, 2)
    d.vars = [v for v in d.vars if v.name not in ("l1", "l2")]
    tau_l = H.tau(s["q"], s["qd"], s["qdd"], s["m1"], s["m2"], l, l, 9.8)
    out.append(
        Identity(
            "3.6",
            "P = [m1 l^2, m2 l^2]: Y(3.7) P == tau of the URDF for equal link lengths l",
            ca.mtimes(_Y_printed(s["q"], s["qd"], s["qdd"]), ca.vertcat(s["m1"] * l**2, s["m2"] * l**2)),
            tau_l,
            d,
            reading="l1 = l2 = l (symbolic), no gravity",
        )
    )
    d, s = _dom("horizontal thesis arm, l1 = l2 = 1", acc=True, fixed_l=1.0, gravity=False)
    tau = H.tau(s["q"], s["qd"], s["qdd"], s["m1"], s["m2"], 1.0, 1.0, 9.8)
    out.append(
        Identity(
            "3.7",
            "Y = [[qdd1, 2 qdd1 + qdd2 + 2 qdd1 c2 - 2 qd1 qd2 s2 - qd2^2 s2 + qdd2 c2], [0, qdd1 + qdd1 c2 + qdd2 + qd1^2 s2]] == dtau/dP of the URDF",
            _Y_printed(s["q"], s["qd"], s["qdd"]),
            ca.jacobian(tau, ca.vertcat(s["m1"], s["m2"])),
            d,
            reading="entries as printed, l = 1",
        )
    )

    # (3.8) form II -------------------------------------------------------------------
    d, s = _dom("thesis arm with gravity, symbolic parameters", acc=True)
    args = (s["m1"], s["m2"], s["l1"], s["l2"], s["g"])
    out.append(
        Identity(
            "3.8",
            "tau = M(q) qdd + h(q, qd) (- J^T Fext): inverse dynamics of the URDF == M qdd + h",
            V.tau(s["q"], s["qd"], s["qdd"], *args),
            ca.mtimes(V.M(s["q"], *args), s["qdd"]) + V.h(s["q"], s["qd"], *args),
            d,
            reading="Fext = 0 (the force term enters both sides identically)",
        )
    )

    # (3.11) Christoffel form -------------------------------------------------------
    d, s = _dom("thesis arm, symbolic parameters")
    args = (s["m1"], s["m2"], s["l1"], s["l2"], s["g"])
    M = V.M(s["q"], *args)
    Hp = _christoffel_printed(M, s["q"], s["qd"])
    out.append(
        Identity(
            "3.11",
            "h_ij = 1/2 sum_k dMij/dqk qdk + 1/2 sum_k (dMik/dqj - dMjk/dqi) qdk gives h(q, qd) qd == Coriolis/centrifugal vector of the URDF",
            ca.mtimes(Hp, s["qd"]),
            V.h(s["q"], s["qd"], *args) - V.g(s["q"], *args),
            d,
            reading="(3.11) applied to the URDF's M; compared with h - g (velocity terms)",
        )
    )

    # (3.12)-(3.15) partial derivatives (horizontal arm, l = 1, P2 = m2 l^2) ---------------
    d, s = _dom("horizontal arm, l = 1 (P2 = m2)", vel=False, fixed_l=1.0, gravity=False)
    M = H.M(s["q"], s["m1"], s["m2"], 1.0, 1.0, 9.8)
    dM1 = ca.jacobian(ca.vec(M), s["q"])[:, 0]
    dM2 = ca.jacobian(ca.vec(M), s["q"])[:, 1]
    P2, s2 = s["m2"], ca.sin(s["q"][1])
    out.append(Identity("3.12", "dM11/dq1 = dM12/dq1 = dM21/dq1 = dM22/dq1 = 0", dM1, ca.DM.zeros(4), d, reading="URDF M, l = 1"))
    out.append(Identity("3.13", "dM11/dq2 = -2 P2 sin q2", dM2[0], -2 * P2 * s2, d, reading="P2 = m2 l^2, l = 1"))
    out.append(
        Identity(
            "3.14",
            "dM12/dq1 = dM21/dq1 = -P2 sin q2 (as printed, d/dq1)",
            ca.vertcat(dM1[2], dM1[1]),
            ca.vertcat(-P2 * s2, -P2 * s2),
            d,
            reading="as printed: derivative with respect to q1",
        )
    )
    out.append(
        Identity(
            "3.14-corrected",
            "dM12/dq2 = dM21/dq2 = -P2 sin q2",
            ca.vertcat(dM2[2], dM2[1]),
            ca.vertcat(-P2 * s2, -P2 * s2),
            d,
            reading="derivative with respect to q2",
        )
    )
    out.append(Identity("3.15", "dM22/dq1 = 0", dM1[3], 0, d, reading="as printed (d/dq1)"))

    # (3.16)-(3.19) elements of h -------------------------------------------------------
    d, s = _dom("horizontal arm, symbolic parameters", gravity=False)
    M = H.M(s["q"], s["m1"], s["m2"], s["l1"], s["l2"], 9.8)
    C = H.C(s["q"], s["qd"], s["m1"], s["m2"], s["l1"], s["l2"], 9.8)
    el = _h_elements(M, s["q"], s["qd"])
    for k, (eid, (i, j)) in enumerate(zip(("3.16", "3.17", "3.18", "3.19"), ((0, 0), (0, 1), (1, 0), (1, 1)))):
        out.append(
            Identity(
                eid,
                f"h{i + 1}{j + 1} as printed (partials of M) == C{i + 1}{j + 1} of (3.11) (Christoffel, URDF)",
                el[k],
                C[i, j],
                d,
                reading=_h_elements.__doc__.split("\n")[3].strip() if k == 0 else "as printed (see ch3.py _h_elements)",
            )
        )
    Hm = ca.blockcat([[el[0], el[1]], [el[2], el[3]]])
    out.append(
        Identity(
            "3.10",
            "h(q, qd) = [[h11, h12], [h21, h22]] (elements (3.16)-(3.19) as printed): h(q, qd) qd == Coriolis/centrifugal vector of the URDF",
            ca.mtimes(Hm, s["qd"]),
            H.h(s["q"], s["qd"], s["m1"], s["m2"], s["l1"], s["l2"], 9.8),
            d,
            reading="form II matrix assembled from the printed elements; horizontal arm (h = velocity terms only)",
        )
    )
    el_c = _h_elements(M, s["q"], s["qd"], printed=False)
    out.append(
        Identity(
            "3.16-corrected",
            "h11 = 1/2 (M11,1 qd1 + M11,2 qd2) + 1/2 [(M11,1 - M11,1) qd1 + (M12,1 - M12,1) qd2] == C11",
            el_c[0],
            C[0, 0],
            d,
            reading="(3.11) with i = j = 1: the bracket vanishes",
        )
    )

    # (3.20) h with gravity -------------------------------------------------------------
    for eid, trig in (("3.20", ca.cos), ("3.20-corrected", ca.sin)):
        d, s = _dom("thesis arm with gravity, symbolic parameters")
        args = (s["m1"], s["m2"], s["l1"], s["l2"], s["g"])
        out.append(
            Identity(
                eid,
                "h = m2 l1 l2 [-(2 qd1 qd2 + qd2^2) %s q2; qd1^2 sin q2] + [(m1+m2) g l1 c1 + m2 g l2 c12; m2 g l2 c12] == h of the URDF"
                % ("cos" if trig is ca.cos else "sin"),
                _h_printed(s["q"], s["qd"], *args, trig=trig),
                V.h(s["q"], s["qd"], *args),
                d,
                reading="as printed (cos q2)" if trig is ca.cos else "sin q2 in the first entry",
            )
        )

    # (3.21)-(3.24) properties of the Christoffel matrix -------------------------------
    d, s = _dom("thesis arm, symbolic parameters")
    args = (s["m1"], s["m2"], s["l1"], s["l2"], s["g"])
    C = V.C(s["q"], s["qd"], *args)
    Md = V.Mdot(s["q"], s["qd"], *args)
    N = Md - 2 * C
    out.append(Identity("3.21", "(Mdot - 2h)^T = -(Mdot - 2h), h the Christoffel matrix (3.11)", N.T, -N, d, reading="h = C of (3.11)"))
    x = d.var("x", 2, -3, 3)
    out.append(
        Identity(
            "3.22",
            "x^T (Mdot/2 - h) x = 0",
            ca.mtimes([x.T, 0.5 * Md - C, x]),
            0,
            d,
            reading="printed with g-dot for x (extraction); h = C of (3.11)",
        )
    )
    k = d.var("k", 2, -3, 3)
    a = d.var("a", 1, -3, 3)
    Cx = V.C(s["q"], x, *args)
    Ck = V.C(s["q"], k, *args)
    out.append(Identity("3.23", "h(q, x) k = h(q, k) x", ca.mtimes(Cx, k), ca.mtimes(Ck, x), d, reading="h = C(q, .) of (3.11)"))
    out.append(
        Identity(
            "3.24",
            "h(q, x + a k) = h(q, x) + a h(q, k)",
            V.C(s["q"], x + a * k, *args),
            Cx + a * Ck,
            d,
            reading="h = C(q, .) of (3.11)",
        )
    )

    # (3.25) Jacobian -------------------------------------------------------------------
    d, s = _dom("thesis arm, symbolic lengths", vel=False, gravity=False)
    J = V.J(s["q"], s["m1"], s["m2"], s["l1"], s["l2"], s["g"])
    Jp = ca.vertcat(J[0, :], J[2, :])  # planar rows x and z (vertical)
    q1, q12 = s["q"][0], s["q"][0] + s["q"][1]
    l1, l2 = s["l1"], s["l2"]
    ent = [-l1 * ca.sin(q1) - l2 * ca.sin(q12), l1 * ca.cos(q1) + l2 * ca.cos(q12), -l2 * ca.sin(q12), l2 * ca.cos(q12)]
    out.append(
        Identity(
            "3.25",
            "J = [[-l1 s1 - l2 s12, l1 c1 + l2 c12], [-l2 s12, l2 c12]] (extraction order, row by row) == planar J of the URDF",
            ca.blockcat([[ent[0], ent[1]], [ent[2], ent[3]]]),
            Jp,
            d,
            reading="entries in extraction order read row-major; URDF planar rows x (0) and z (2)",
        )
    )
    out.append(
        Identity(
            "3.25-corrected",
            "J = [[-l1 s1 - l2 s12, -l2 s12], [l1 c1 + l2 c12, l2 c12]] (column layout) == planar J of the URDF",
            ca.blockcat([[ent[0], ent[2]], [ent[1], ent[3]]]),
            Jp,
            d,
            reading="entries in extraction order read column by column",
        )
    )
    return out
