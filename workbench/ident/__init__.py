"""Identification of the robot the user has: excitation design, identification from logs.

The modules::

    columns.py     the identification regressor: the model's rigid-body regressor plus
                   drive-term columns (armature, viscous, Coulomb, offset); base parameters
    fourier.py     finite Fourier series trajectories
    excite.py      excitation design (``wb.excitation``, ``workbench excite``)
    data.py        logs: reading and checking, filtering, derivatives, decimation (``wb.log``)
    estimate.py    OLS, WLS and an autocorrelation- and leverage-corrected covariance, the
                   processing term; confidence regions
    consistent.py  the physically consistent fit (pseudo-inertia PSD) and the identified URDF
    identify.py    ``wb.identify`` and its result; ``workbench identify``
    report.py      ``workbench identify --report``: report.html (predictions, residuals,
                   parameters, feasibility of M)
    synthetic.py   logs with a known truth: a changed URDF and drive terms run on MuJoCo

The drive-term columns are the model's (:mod:`workbench.model.regressor`); the identified robot
(``ident.robot``) carries the identified drive terms (:mod:`workbench.model.drive`) into the model,
the plants and the C code.
"""
from __future__ import annotations

import sys
import types

__all__ = ["excitation", "random_excitation", "identify", "log"]


class _Package(types.ModuleType):
    """This package, whose name ``identify`` stays the function: the first import of the submodule
    ``identify.py`` would otherwise rebind it to that module (the import system sets a package's
    attribute to each submodule it loads), so that ``workbench.ident.identify(...)`` failed after
    any import of :mod:`workbench.ident.identify`. The submodule stays in ``sys.modules``."""

    def __setattr__(self, name, value):
        if name == "identify" and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


def excitation(*args, **kwargs):
    """Design an excitation trajectory; see :func:`workbench.ident.excite.excitation`."""
    from .excite import excitation as _ex

    return _ex(*args, **kwargs)


def random_excitation(*args, **kwargs):
    """A random Fourier trajectory; see :func:`workbench.ident.excite.random_excitation`."""
    from .excite import random_excitation as _ex

    return _ex(*args, **kwargs)


def identify(*args, **kwargs):
    """Identify a robot's parameters from logs; see :func:`workbench.ident.identify.identify`."""
    from .identify import identify as _id

    return _id(*args, **kwargs)


def log(*args, **kwargs):
    """Write a simulation's samples as an identification log; see :func:`workbench.ident.data.log`."""
    from .data import log as _log

    return _log(*args, **kwargs)


sys.modules[__name__].__class__ = _Package
