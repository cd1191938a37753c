r"""Claims on the numeric model read on the exact model (:func:`exact_residual`).

``robot.symbolic()`` folds its float constants when CasADi builds the graph, in different
orders along different algorithms (CRBA ``M``, RNEA ``h``, ABA ``Minv``): ``h - C v - g`` is
about ``1e-16``, not 0, in exact arithmetic, so an identity that holds by the structure of
rigid-body dynamics is not a formal identity of the claim's graph. Every call of the numeric
model's Functions on SX arguments is recorded (:mod:`workbench.model.calls`); this module
rebuilds the claim's graph with every recorded output replaced by the same Function of
``robot.symbolic("constants")`` (every placement, inertia and gravity a symbol of ``kappa``,
:mod:`workbench.model.generic`) on the rebuilt arguments, and appends ``kappa`` (a point box
at the URDF's values) to the domain; the constants that are 0 in the URDF (zero offsets,
products of inertia, quaternion components) stay 0, so that the numeric outputs' structural
zeros are zeros of the exact model too (checked per call). The identity test then proves the
rebuilt residual for every value of ``kappa``: for every arm with the robot's kinematic tree
(those zeros kept), in particular the URDF's one, whose numeric model is the float graph of the
claim up to the rounding of its folded constants.

The rewrite walks the claim's SX nodes (``SX.dep``, ``SX.op``) above the recorded outputs.
A node that the user's arithmetic built *from inside* a model Function (a ``jacobian`` of
``M(q)`` taken by the user) is not a recorded output and stays a float graph: such a claim is
not rebuilt exactly; so is an expression that CasADi simplified into an output's own operands
(``Minv[i, j] * c``, a division), and the evidence counts those nodes (:meth:`ExactModel.leaks`).
A non-zero constant entry of a model output (a constant of the arm, ``M[n-1, n-1]``) stays the
float first (consistent where the claim's arithmetic folded it with other constants); if that
fails it is read on the exact model too (``replace_constants``).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from ..model.calls import DERIVATIVES, EXACT_PREFIX, apply_steps, lookup, operands, original
from .domain import Domain, Var

__all__ = ["ExactModel", "exact_residual", "prove_on_exact_model", "MAX_NODES"]

#: Graphs with more nodes than this are not rebuilt (the walk is in Python).
MAX_NODES = 400_000


def _check_constants(name, num, ex, kappa, k0, args):
    """A constant entry of a numeric output: 0 must be 0 in the exact model; another constant must
    be a constant of the arm there (a function of ``kappa`` alone) equal to it at the nominal values.
    Returns ``{element hash of the float constant: its exact-model expression}``."""
    out = {}
    for i in range(num.shape[0]):
        for j in range(num.shape[1]):
            a, b = num[i, j], ex[i, j]
            if not a.is_constant():
                continue
            if b.is_constant() and float(a) == float(b):
                continue
            ok = float(a) != 0 and not ca.depends_on(b, args)
            if ok:
                val = float(ca.Function("c", [kappa], [b])(k0))
                ok = abs(val - float(a)) <= 1e-9 * (1 + abs(float(a)))
            if not ok:
                raise WorkbenchError(f"{name}[{i}, {j}] is the constant {float(a):g} in the numeric model but not a constant of "
                                     "the arm in the exact one (a structure of the URDF's arm that the exact model does not have)")
            out[a.element_hash()] = b
    return out


def _constant_value(num, b, ex):
    """The float value of the numeric output's constant entry whose exact expression is ``b``."""
    num, ex = ca.densify(num), ca.densify(ex)
    for i in range(num.shape[0]):
        for j in range(num.shape[1]):
            if num[i, j].is_constant() and ex[i, j].element_hash() == b.element_hash():
                return float(num[i, j])
    raise WorkbenchError("constant entry not found")


def _kappa_name(robot_name):
    return EXACT_PREFIX + "".join(c if c.isalnum() else "_" for c in robot_name)


class ExactModel:
    """Rewrites SX expressions with the recorded numeric-model calls replaced by the exact model."""

    def __init__(self, replace_constants=False):
        self.replace_constants = replace_constants
        self.memo = {}  # element hash -> rebuilt scalar SX
        self.kappas = {}  # robot name -> (kappa symbol, nominal values, exact model)
        self.calls = {}  # Function name -> number of recorded calls replaced
        self.twins = {}  # id(CallRecord) -> (record, its outputs on the exact model)
        self.constants = {}  # element hash of a float constant output (a constant of the arm) -> its exact expression
        self.pending_constants = False  # constants found after the walk began: walk again
        self.constant_entries = []  # (robot name, exact expression, float value) of the constant entries of outputs
        self.pinned = {}  # robot name -> [(kappa name, float value of the output entry pinned)]
        self.visited = 0
        self.active = set()  # records whose arguments are being rebuilt
        self.nodes = {}  # element hash -> the operands of a node rebuilt by its operation (for leaks)

    def restart(self):
        """Forget the rebuilt nodes (not the constants found): the next walk replaces those too."""
        self.memo, self.twins, self.calls, self.pending_constants, self.visited, self.active = {}, {}, {}, False, 0, set()
        self.nodes = {}

    # ------------------------------------------------------------------
    def _kappa(self, model):
        """``(kappa symbol, its nominal values, the kappa argument, the exact model)`` of ``model``'s robot:
        the constants that are 0 in the URDF (zero offsets, products of inertia, quaternion
        components) stay 0, the others are the symbol's entries."""
        name = model.robot.name
        if name not in self.kappas:
            exact = model.robot.symbolic("constants")
            k0 = np.asarray(exact.parameterization.nominal["kappa"], float)
            live = np.flatnonzero(k0 != 0)
            sym = ca.SX.sym(_kappa_name(name), live.size)
            arg = [ca.SX(0)] * k0.size
            for j, i in enumerate(live):
                arg[i] = sym[j]
            self.kappas[name] = (sym, k0[live], ca.vertcat(*arg), exact)
        return self.kappas[name]

    def pin_constants(self):
        """Pin the constant entries of the outputs (a constant of the arm, ``M[n-1, n-1] = I_zz + armature``)
        to their float values in the numeric model: one constant ``kappa_j`` that the entry is affine in
        (a constant coefficient) is solved for, ``kappa_j = (c - rest) / coef``, and leaves ``kappa``.

        The exact model's entry is then formally the claim's float ``c``, wherever the claim's arithmetic
        folded it; the proof holds for every arm whose entry is ``c``, the URDF's arm among them (up to the
        rounding of ``c``). Call :meth:`restart` and walk again after it. Raises WorkbenchError if an entry
        is affine in no free constant."""
        by_robot = {}
        for name, b, c in self.constant_entries:
            by_robot.setdefault(name, []).append((b, c))
        for name, entries in by_robot.items():
            sym, k0, arg, exact = self.kappas[name]
            free, syms, vals, idx = list(range(sym.numel())), [], [], []
            for b, c in entries:
                if syms:
                    b = ca.substitute(b, ca.vertcat(*syms), ca.vertcat(*vals))
                for j in free:
                    s = sym[j]
                    if not ca.depends_on(b, s) or not ca.is_linear(b, s):
                        continue
                    coef = ca.jacobian(b, s)
                    if not coef.is_constant() or float(coef) == 0:
                        continue
                    val = (c - ca.substitute(b, s, 0)) / float(coef)
                    vals = [ca.substitute(v, s, val) for v in vals]
                    syms.append(s)
                    vals.append(val)
                    idx.append(j)
                    free.remove(j)
                    break
                else:
                    raise WorkbenchError(f"a constant entry {c:g} of an output is affine in no free constant of the exact model")
            arg = ca.substitute(arg, ca.vertcat(*syms), ca.vertcat(*vals))
            kf = ca.vertcat(*[sym[j] for j in free])
            at = np.array(ca.Function("pin", [kf], [ca.vertcat(*vals)])(k0[free])).ravel()
            want = k0[idx]
            if not np.allclose(at, want, rtol=1e-9, atol=1e-12):  # the URDF's arm must satisfy the pins
                raise WorkbenchError(f"pinned constants {at} differ from the URDF's {want}")
            self.pinned[name] = [(str(s), c) for s, (_, c) in zip(syms, entries)]
            self.kappas[name] = (ca.vertcat(*[sym[j] for j in free]), k0[free], arg, exact)

    def _derivative_twin(self, rec):
        """``casadi.<name>`` of the rebuilt arguments (the outputs unchanged if no argument changed)."""
        args = [self.matrix(a) if isinstance(a, ca.SX) else a for a in rec.args]
        same = all(not isinstance(a, ca.SX) or all(x.element_hash() == y.element_hash() for x, y in zip(a.nonzeros(), b.nonzeros()))
                   for a, b in zip(args, rec.args))
        if same:
            return [ca.densify(o) for o in rec.outs]
        outs = original(rec.name)(*args)
        self.calls["casadi." + rec.name] = self.calls.get("casadi." + rec.name, 0) + 1
        return [ca.densify(ca.SX(o)) for o in (list(outs) if isinstance(outs, (list, tuple)) else [outs])]

    def _twin(self, rec):
        key = id(rec)
        if key not in self.twins and rec.model is None:
            self.twins[key] = (rec, self._derivative_twin(rec))
        if key not in self.twins:
            _, _, kappa, exact = self._kappa(rec.model)
            args = [self.matrix(a) for a in rec.args]
            f = getattr(exact, rec.name)
            outs = ca.Function.__call__(f, *args, kappa)
            outs = [ca.densify(ca.SX(o)) for o in (list(outs) if isinstance(outs, (list, tuple)) else [outs])]
            sym, k0, _, _ = self._kappa(rec.model)
            free = ca.symvar(ca.vertcat(*[ca.vec(a) for a in args]))
            free = ca.vertcat(*free) if free else ca.SX(0, 1)
            for o_num, o_ex in zip(rec.outs, outs):
                for h, b in _check_constants(rec.name, ca.densify(o_num), o_ex, sym, k0, free).items():
                    if h not in self.constants:
                        self.constants[h] = b
                        self.constant_entries.append((rec.model.robot.name, b, _constant_value(o_num, b, o_ex)))
                        self.pending_constants = self.replace_constants
            self.twins[key] = (rec, outs)
            self.calls[rec.name] = self.calls.get(rec.name, 0) + 1
        return self.twins[key][1]

    def scalar(self, e):
        """The rebuilt scalar SX of the scalar node ``e`` (iterative post-order walk)."""
        memo = self.memo
        h0 = e.element_hash()
        if h0 in memo:
            return memo[h0]
        stack = [e]
        while stack:
            n = stack[-1]
            h = n.element_hash()
            if h in memo:
                stack.pop()
                continue
            if n.is_leaf():
                memo[h] = self.constants.get(h, n) if (self.replace_constants and n.is_constant()) else n
                stack.pop()
                continue
            hit = lookup(h)
            if hit is not None:  # (the record keeps the node alive: its hash is not reused)
                rec, i, k, how = hit
                # the twin's arguments first
                pending = [a for arg in rec.args if isinstance(arg, ca.SX) for a in arg.nonzeros()
                           if not a.is_leaf() and a.element_hash() not in memo]
                if pending and id(rec) in self.active:
                    hit = None  # a node of a derivative's own expression: read it as it is built
                elif pending:
                    self.active.add(id(rec))
                    stack.extend(pending)
                    continue
            if hit is not None:
                self.active.discard(id(rec))
                out = rec.outs[i]
                rows, cols = out.sparsity().get_triplet()
                t = self._twin(rec)[i][rows[k], cols[k]]
                memo[h] = apply_steps(t, how)
                stack.pop()
                continue
            nd = n.n_dep()
            deps = [n.dep(j) for j in range(nd)]
            pending = [d for d in deps if d.element_hash() not in memo]
            if pending:
                stack.extend(pending)
                continue
            self.nodes[h] = deps
            self.visited += 1
            if self.visited > MAX_NODES:
                raise WorkbenchError(f"graph above {MAX_NODES} nodes")
            new = [memo[d.element_hash()] for d in deps]
            if all(a.element_hash() == d.element_hash() for a, d in zip(new, deps)):
                memo[h] = n
            elif nd == 1:
                memo[h] = ca.SX.unary(n.op(), new[0])
            elif nd == 2:
                memo[h] = ca.SX.binary(n.op(), new[0], new[1])
            else:
                raise WorkbenchError(f"SX operation {n.op()} with {nd} arguments")
            stack.pop()
        return memo[h0]

    def matrix(self, x):
        """The rebuilt SX matrix of ``x`` (same sparsity)."""
        x = ca.SX(x)
        nz = x.nonzeros()
        if not nz:
            return x
        return ca.SX(x.sparsity(), ca.vertcat(*[self.scalar(e) for e in nz]))

    def domain(self, d):
        """``d`` with the ``kappa`` of every exact model used appended (a point box at its nominal values)."""
        out = Domain(d.description)
        out.vars = list(d.vars) + [Var(_kappa_name(name), k, k0.copy(), k0.copy()) for name, (k, k0, _, _) in self.kappas.items()]
        out.params = dict(d.params)
        return out

    def leaks(self):
        """``{Function name: (inside, derived)}``, nodes of the claim's graph that stay float graphs:
        ``inside``, nodes from inside a replaced call's outputs (CasADi simplified an expression of
        an output into the output's own operands, e.g. ``(a / b) * c``); ``derived``, nodes built
        from the model's inner nodes deeper than an output's operands (a derivative taken through
        the model's graph that is not recorded, :mod:`workbench.model.calls`)."""
        inner, shallow, seen = {}, set(), set()
        for rec, _ in self.twins.values():
            if rec.model is None:  # a recorded derivative
                continue
            args = {e.element_hash() for a in rec.args for e in a.nonzeros()}
            stack = [e for o in rec.outs for e in o.nonzeros() if not e.is_leaf()]
            outs = {e.element_hash() for e in stack}
            chain = [y for e in stack for y, _ in operands(e)]
            outs |= {y.element_hash() for y in chain}
            shallow |= {n.dep(j).element_hash() for n in stack + chain for j in range(n.n_dep())}
            while stack:
                n = stack.pop()
                h = n.element_hash()
                if h in seen or h in args or n.is_leaf():
                    continue
                seen.add(h)
                if h not in outs:
                    inner[h] = rec.name
                stack.extend(n.dep(j) for j in range(n.n_dep()))
        out = {}
        for h in self.memo:
            if h in inner:
                a, b = out.get(inner[h], (0, 0))
                out[inner[h]] = (a + 1, b)
            elif h in self.nodes:
                deep = [d.element_hash() for d in self.nodes[h] if d.element_hash() in inner and d.element_hash() not in shallow]
                if deep:
                    a, b = out.get(inner[deep[0]], (0, 0))
                    out[inner[deep[0]]] = (a, b + 1)
        return out

    def describe(self):
        return {"models": {name: f'robot.symbolic("constants") of {name}: {k.numel()} constants symbolic, those that are 0 in the URDF kept 0'
                           for name, (k, _, _, _) in self.kappas.items()},
                "calls_replaced": dict(sorted(self.calls.items())),
                "constants_replaced": len(self.constants) if self.replace_constants else 0,
                "constants_pinned": {name: [f"{k} solved so that the output's constant entry is {c!r}" for k, c in pins]
                                     for name, pins in self.pinned.items()},
                "statement": "every recorded call of the numeric model's Functions (robot.symbolic()) in the claim's graph is replaced "
                             "by the same Function of robot.symbolic('constants') on the rebuilt arguments; the rebuilt residual is "
                             "proven for every kappa (every arm with this kinematic tree, any placements, inertias and gravity whose "
                             "constants that are 0 in the URDF stay 0), the URDF's arm among them, whose numeric model is the claim's float graph up to the rounding of its folded constants"}


def exact_residual(claim, replace_constants=False, pin=False):
    """``(residual, domain, ExactModel)`` of ``claim`` read on the exact model, or ``(None, reason, None)``.

    ``replace_constants``: also read the float constants of the arm among the outputs (``M[n-1, n-1]``,
    a function of ``kappa`` alone in the exact model) on the exact model, wherever that float node
    stands in the claim's graph; without it they stay floats (consistent wherever the claim's
    arithmetic folded them with other constants, e.g. inside the QR of ``casadi.solve``).
    ``pin``: instead, solve one constant of the exact model per such entry so that the entry is
    formally the float (:meth:`ExactModel.pin_constants`): consistent wherever the float stands.

    ``claim.exact_sides(rewrite)`` (an :class:`~.identity.Identity`; a Lyapunov step's sub-claim
    differentiates the rebuilt ``V`` along the rebuilt flow) gives the rebuilt ``(lhs, rhs)``.
    """
    em = ExactModel(replace_constants)
    try:
        lhs, rhs = claim.exact_sides(em.matrix)
        if em.pending_constants:  # a float constant of the arm (M[n-1, n-1]): read it on the exact model too
            em.restart()
            lhs, rhs = claim.exact_sides(em.matrix)
        if pin:
            if not em.constant_entries:
                return None, "no constant entry of an output to pin", None
            em.pin_constants()
            em.restart()
            lhs, rhs = claim.exact_sides(em.matrix)
    except WorkbenchError as exc:
        return None, f"exact model not built ({exc})", None
    if not em.kappas:
        return None, "no call of the numeric model's Functions (robot.symbolic()) recorded in the claim's graph", None
    return ca.SX(lhs) - ca.SX(rhs), em.domain(claim.domain), em


def prove_on_exact_model(claim, budget, seed):
    """``(True, how, certificate)`` if the claim's residual read on the exact model passes the
    identity test, else ``(None, why, None)``."""
    import time

    from .identity_test import identity_test

    t0 = time.monotonic()
    r, dom, em = exact_residual(claim)
    if r is None:
        return None, dom, None
    ok, c = identity_test(r, dom, seed=seed, deadline=t0 + 20.0 * budget)
    # the arm's float constants among the outputs (M[n-1, n-1]): pinned, or else read on the exact model
    for mode in ("pin", "replace_constants") if not ok and em.constants else ():
        r2, dom2, em2 = exact_residual(claim, **{mode: True})
        if r2 is None:
            c = f"{c}; {mode}: {dom2}"
            continue
        ok2, c2 = identity_test(r2, dom2, seed=seed, deadline=t0 + 20.0 * budget)
        if ok2:
            ok, c, em = ok2, c2, em2
            break
        what = "pinned to their floats" if mode == "pin" else "read on it too"
        c = f"{c}; with the arm's {len(em.constants)} float constants {what}: {c2}"
    if not ok:
        leaks = em.leaks()
        inside = {k: a for k, (a, _) in leaks.items() if a}
        derived = {k: b for k, (_, b) in leaks.items() if b}
        if derived:
            c += ("; the claim's graph computes nodes from the inner graph of "
                  + ", ".join(f"{k} ({v}, using {inside.get(k, 0)} inner nodes)" for k, v in sorted(derived.items()))
                  + ": a derivative through the model's graph not taken by casadi." + "/".join(DERIVATIVES)
                  + " (those are recorded and differentiated on the exact model), e.g. Function.jacobian() / forward / reverse, "
                  "or a jacobian bound from casadi before the first recorded model call; it stays a float graph")
        elif inside:
            c += ("; the claim's graph uses nodes from inside the outputs of " + ", ".join(f"{k} ({v})" for k, v in sorted(inside.items()))
                  + " (CasADi simplified an expression of an output, e.g. (a / b) * c, into the output's own operands): "
                  "those stay float graphs, not read on the exact model")
        return None, f"on the exact model (robot.symbolic('constants')): {c}", None
    c["data"]["exact_model"] = em.describe()
    b = c["data"]
    return True, (f"identity test on the exact model (robot.symbolic('constants'), kappa symbolic) mod {len(b['primes'])} random "
                  f"{b['prime_bits']}-bit primes gives 0 (error probability {b['error_bound']})"), c
