"""Two small co-simulation masters of the controller and plant FMUs, for checks, benchmarks and examples.

Both need an FMI importer installed (``pip install fmpy libcosimpy``; the ``test`` extra has them):

* :func:`closed_loop_fmpy`, written on FMPy's ``FMU2Slave``: at each sample :math:`t_k` it reads
  the plant's ``q, qd``, sets them and the reference samples as the controller's inputs, reads
  ``tau`` (direct feedthrough: the torque of :math:`t_k`), sets it on the plant, then steps both
  FMUs by one period. This is the sampled-data run with ``delay = 0``.
* :func:`closed_loop_libcosim`, libcosim's fixed-step master (``libcosimpy``) with the connections
  ``q -> y``, ``qd -> yd``, ``tau -> tau`` and the reference set by an override manipulator before
  each step. libcosim steps every FMU first and transfers the outputs after the step, so the plant
  integrates over :math:`[t_k, t_{k+1}]` the torque the controller output after its previous step:
  the torque computed at :math:`t_{k-1}` (the controller's outputs hold the last period's torque
  until new inputs are set). This is the sampled-data run with ``delay = 1``.

The reference samples are the design's own (:func:`reference_samples`). Each returns
``{"t", "q", "qd", "tau"}`` at the samples; ``tau`` is the controller's output the plant got over
each period, before the plant's saturation (libcosim's row 0: NaN, not observed before the first step).
"""
from __future__ import annotations

import numpy as np

__all__ = ["reference_samples", "closed_loop_fmpy", "closed_loop_libcosim", "variable_refs", "FmuSlave"]


def reference_samples(design, ts):
    """``(K, nq + 2 nv)``: the design's ``qr, qrd, qrdd`` at the times ``ts``."""
    from ..sim.sampled_parts import reference_function

    ref = reference_function(design.closed_loop())
    p = design.parameter_values()
    return np.array([np.concatenate([np.asarray(a, dtype=float).ravel() for a in ref(float(t), p)]) for t in ts])


def variable_refs(path):
    """``{name: value reference}`` of an FMU's variables."""
    from fmpy import read_model_description

    return {v.name: v.valueReference for v in read_model_description(str(path)).modelVariables}


def _block(vr, name):
    out, i = [], 1
    while f"{name}[{i}]" in vr:
        out.append(vr[f"{name}[{i}]"])
        i += 1
    return out


class FmuSlave:
    """An FMU instantiated and initialized through FMPy's ``FMU2Slave`` (``unzipdir``: an extracted FMU)."""

    def __init__(self, path, unzipdir=None, start_time=0.0):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path if unzipdir is None else unzipdir))
        self.unzipdir = unzipdir or extract(str(path))
        ident = md.coSimulation.modelIdentifier
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.unzipdir, modelIdentifier=ident, instanceName=ident)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.vr = {v.name: v.valueReference for v in md.modelVariables}

    def refs(self, *names):
        return [r for n in names for r in _block(self.vr, n)]

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def closed_loop_fmpy(controller, plant, design, rate, samples):
    """The two FMUs in closed loop for ``samples`` periods (module docstring); FMPy's ``FMU2Slave``.

    ``controller`` and ``plant`` are FMU paths or :class:`FmuSlave` objects (closed here when paths).
    """
    own = not isinstance(controller, FmuSlave)
    c = FmuSlave(controller) if own else controller
    p = FmuSlave(plant) if own else plant
    dt = 1.0 / float(rate)
    ts = np.arange(int(samples)) * dt
    R = reference_samples(design, ts)
    vin, vref, vtau = c.refs("y", "yd"), c.refs("qr", "qrd", "qrdd"), c.refs("tau")
    vx, vptau = p.refs("q", "qd"), p.refs("tau")
    nq = len(p.refs("q"))
    X, T = np.zeros((ts.size, len(vx))), np.zeros((ts.size, len(vtau)))
    for k, t in enumerate(ts):
        X[k] = p.fmu.getReal(vx)
        c.fmu.setReal(vin + vref, list(X[k]) + list(R[k]))
        T[k] = c.fmu.getReal(vtau)
        p.fmu.setReal(vptau, list(T[k]))
        c.fmu.doStep(float(t), dt)
        p.fmu.doStep(float(t), dt)
    if own:
        c.close()
        p.close()
    return {"t": ts, "q": X[:, :nq], "qd": X[:, nq:], "tau": T}


def closed_loop_libcosim(controller, plant, design, rate, samples):
    """The two FMUs in closed loop under libcosim's fixed-step master (module docstring)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    dt = 1.0 / float(rate)
    step_ns = int(round(dt * 1e9))
    if abs(step_ns * 1e-9 - dt) > 1e-12 * dt:
        raise ValueError(f"libcosim steps in whole nanoseconds; the period {dt!r} s is not one")
    cvr, pvr = variable_refs(controller), variable_refs(plant)
    ex = CosimExecution.from_step_size(step_ns)
    ci = ex.add_local_slave(CosimLocalSlave(fmu_path=str(controller), instance_name="controller"))
    pi = ex.add_local_slave(CosimLocalSlave(fmu_path=str(plant), instance_name="plant"))
    for src, dst in (("q", "y"), ("qd", "yd")):
        for a, b in zip(_block(pvr, src), _block(cvr, dst)):
            ex.connect_real_variables(pi, a, ci, b)
    for a, b in zip(_block(cvr, "tau"), _block(pvr, "tau")):
        ex.connect_real_variables(ci, a, pi, b)
    man = CosimManipulator.create_override()
    ex.add_manipulator(man)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    ts = np.arange(int(samples)) * dt
    R = reference_samples(design, ts)
    vref = _block(cvr, "qr") + _block(cvr, "qrd") + _block(cvr, "qrdd")
    vq, vqd, vtau = _block(pvr, "q"), _block(pvr, "qd"), _block(cvr, "tau")
    Q, QD, T = (np.full((ts.size, len(v)), np.nan) for v in (vq, vqd, vtau))
    for k in range(ts.size):
        man.slave_real_values(ci, vref, [float(v) for v in R[k]])
        Q[k], QD[k] = obs.last_real_values(pi, vq), obs.last_real_values(pi, vqd)
        if k:  # the controller's output after the previous step: what the plant gets over this one
            T[k] = obs.last_real_values(ci, vtau)
        if not ex.step():
            raise RuntimeError(f"libcosim: the step at t = {ts[k]:g} s failed")
    return {"t": ts, "q": Q, "qd": QD, "tau": T}
