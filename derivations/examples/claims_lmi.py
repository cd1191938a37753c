"""Existence claims as LMI feasibility (``workbench check --source`` this file).

"There is P > 0 with A^T P + P A < 0" for the linearised error dynamics of a
high-gain observer; the engine solves the LMI (cvxpy + Clarabel), verifies the found P
exactly (rational LDL^T) and returns it as the certificate. With a decay rate mu the
claim is "A^T P + P A + 2 mu P < 0", i.e. every pole has real part below -mu.
"""
from __future__ import annotations

import numpy as np

from workbench.claims import LyapunovLMI

__all__ = ["claims"]


def _hgo(L1, L2, n=2):
    I = np.eye(n)
    return np.block([[-L1 * I, I], [-L2 * I, np.zeros((n, n))]])


def claims():
    A = _hgo(20.0, 100.0)  # poles of s^2 + 20 s + 100: -10 (double)
    return [
        LyapunovLMI("lmi/hgo", "exists P > 0 with A^T P + P A < 0 (HGO error dynamics, L1 = 20, L2 = 100)", A),
        LyapunovLMI("lmi/hgo-decay", "exists P > 0 with A^T P + P A + 2 mu P < 0, mu = 5 (poles left of -5)", A, decay=5.0),
    ]
