"""Claim statements written in plain text (``Vdot <= -e^T K e``) as HTML mathematics.

:func:`pretty_statement` typesets the identifiers of a statement: Greek names, accents
(``hat``, ``tilde``, ``dot``, ``dd``), subscripts (``lambda1``, ``q_r``), superscripts
(``e^T``) and operators (``<=``, ``||``); English words stay as they are. The claims tables
of a report (:mod:`.claims_table`) show statements this way.
"""
from __future__ import annotations

import re

__all__ = ["pretty_statement"]

_GREEK = {
    "alpha": "α", "beta": "β", "gamma": "γ", "Gamma": "Γ", "delta": "δ", "Delta": "Δ", "eps": "ε", "epsilon": "ε",
    "zeta": "ζ", "eta": "η", "theta": "θ", "Theta": "Θ", "lambda": "λ", "Lambda": "Λ", "mu": "μ", "xi": "ξ",
    "pi": "π", "sigma": "σ", "varsigma": "ς", "tau": "τ", "phi": "φ", "Phi": "Φ", "omega": "ω", "Omega": "Ω",
}
_ACCENT = {"hat": "\u0302", "tilde": "\u0303", "dot": "\u0307", "dd": "\u0308"}
_UPRIGHT = {"sin", "cos", "tan", "exp", "log", "max", "min", "sqrt", "diag", "det", "sum", "tr", "sign"}
_IDENT = re.compile(r"(?P<base>[A-Za-z]+?)(?P<num>\d*)(?P<acc>hat|tilde|dot|dd)?(?P<acc2>_dot)?(?:_(?P<sub>[A-Za-z0-9]+))?")
_TOKEN = re.compile(r"(?P<sup>\^(?:\{[^{}]*\}|\([^()]*\)|-?[A-Za-z0-9]+))|(?P<id>[A-Za-z_][A-Za-z0-9_]*)|(?P<op><=|>=|>>|<<|!=|==|->|\|\||\*)|(?P<other>.)", re.S)
_WORDS = {"that", "what", "chat", "add", "odd", "a", "at", "is", "as", "in", "of", "on", "to", "by", "or", "if", "it", "be"}
_OPS = {"<=": "≤", ">=": "≥", ">>": "≫", "<<": "≪", "!=": "≠", "==": "=", "->": "→", "||": "‖", "*": "·"}


def _math_ident(tok):
    """``lambda1`` -> λ<sub>1</sub>, ``ahat`` -> â, ``qdd_r`` -> q̈<sub>r</sub>; English words unchanged."""
    import html as _h

    m = _IDENT.fullmatch(tok)
    if tok in _UPRIGHT or tok.lower() in _WORDS:
        return _h.escape(tok)
    if not m:
        return _h.escape(tok)
    base = m.group("base")
    if not (len(base) == 1 or base in _GREEK):
        return _h.escape(tok)
    out = _GREEK.get(base, base)
    for acc in (m.group("acc"), "dot" if m.group("acc2") else None):
        if acc:
            out += _ACCENT[acc]
    subs = [x for x in (m.group("num"), m.group("sub")) if x]
    sub = ",".join(_GREEK.get(x, x) for x in subs)
    return f"<i>{out}</i>" + (f"<sub>{sub}</sub>" if sub else "")


def pretty_statement(text):
    """A printed statement in plain text (``Vdot <= -e^T K e``) as HTML mathematics (V̇ ≤ −eᵀ K e).

    .. math::

        \\texttt{lambda1} \\mapsto \\lambda_1,\\quad \\texttt{e\\^{}T} \\mapsto e^{T},\\quad
        \\texttt{<=} \\mapsto \\le,\\quad \\texttt{||S||} \\mapsto \\lVert S \\rVert

    Greek names, accents (``hat``, ``tilde``, ``dot``, ``dd``), subscripts and
    superscripts become typeset symbols; words that are not single letters or
    Greek names stay as they are.

    Parameters
    ----------
    text : str
        The statement as written in a claim (plain text).

    Returns
    -------
    str
        HTML: a ``<span class="stmt">`` of escaped text, ``<i>``, ``<sub>`` and ``<sup>``.
    """
    import html as _h

    out, prev = [], " "
    for m in _TOKEN.finditer(text):
        kind, tok = m.lastgroup, m.group()
        if kind == "sup":
            body = tok[1:]
            if body[:1] in "{(":
                body = body[1:-1]
            out.append(f"<sup>{pretty_statement(body)}</sup>")
        elif kind == "id":
            out.append(_h.escape(tok) if prev == "'" else _math_ident(tok))
        elif kind == "op":
            out.append(_h.escape(_OPS[tok]))
        elif tok == "-" and (prev in " (=[,;:" or not out):
            out.append("\u2212")
        else:
            out.append(_h.escape(tok))
        prev = tok[-1:]
    return '<span class="stmt">' + "".join(out) + "</span>"
