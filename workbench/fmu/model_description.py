"""The one variable table of an FMU: ``modelDescription.xml`` and the C ``config.h`` both come from it.

A :class:`VariableTable` holds every Real of an FMU in value-reference order: the declared
variables (inputs, outputs, parameters, locals; structured names, 1-based: ``y[1]``) and,
after them, hidden slots that only the model's C code uses (a sample counter, the plant's
state, the integrator's step size). The glue keeps all of them in one array indexed by value
reference (``workbench/fmu/c/glue.h``), so the table also says in which modes the glue lets
an importer set each one (:data:`SETTABLE_MODES`).
"""
from __future__ import annotations

import hashlib
import uuid
from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr

__all__ = ["Variable", "VariableTable", "SETTABLE_MODES", "model_description_xml", "config_header", "guid_of",
           "build_description_xml", "c_array"]

#: Modes of the glue (``glue.h``: 1 instantiated, 2 initialization, 4 step) in which a variable may be
#: set, by ``(causality, variability)``; anything else is read-only.
SETTABLE_MODES = {("input", "continuous"): 7, ("input", "discrete"): 7, ("parameter", "tunable"): 7,
                  ("parameter", "fixed"): 3, ("local", "discrete"): 3}


@dataclass
class Variable:
    """One declared scalar Real (FMI 2.0 ``ScalarVariable``)."""

    name: str
    vr: int
    causality: str
    variability: str
    start: float | None = None
    initial: str | None = None
    description: str = ""
    unit: str | None = None
    #: For an output: the names of the inputs it depends on directly (``ModelStructure``); for a
    #: derivative (Model Exchange), the states and inputs it depends on.
    depends: tuple = ()
    #: For a derivative: the name of its state.
    derivative: str | None = None


@dataclass
class VariableTable:
    """Every Real of one FMU (module docstring)."""

    variables: list = field(default_factory=list)
    hidden: list = field(default_factory=list)  # (name, size, start values)

    @property
    def n_declared(self):
        return len(self.variables)

    @property
    def n_reals(self):
        return self.n_declared + sum(n for _, n, _ in self.hidden)

    def block(self, name, size, causality, variability, starts=None, *, initial=None, description="", unit=None,
              depends=(), derivative_of=None):
        """Declare ``name[1..size]`` (structured names); return the value reference of the first."""
        if self.hidden:
            raise ValueError("internal: declared variables come before the hidden slots")
        vr0 = self.n_declared
        for i in range(int(size)):
            start = None if starts is None else float(starts[i])
            self.variables.append(Variable(f"{name}[{i + 1}]", vr0 + i, causality, variability, start, initial,
                                           description, unit, tuple(depends[i]) if depends and not isinstance(
                                               depends[0], str) else tuple(depends),
                                           None if derivative_of is None else f"{derivative_of}[{i + 1}]"))
        return vr0

    def scalar(self, name, causality, variability, start=None, *, initial=None, description="", unit=None, depends=(),
               derivative_of=None):
        vr = self.n_declared
        self.variables.append(Variable(name, vr, causality, variability, start, initial, description, unit,
                                       tuple(depends), derivative_of))
        return vr

    def hide(self, name, size, starts=None):
        """A hidden block of ``size`` slots (not in ``modelDescription.xml``); its first value reference."""
        vr = self.n_reals
        self.hidden.append((name, int(size), [0.0] * int(size) if starts is None else [float(v) for v in starts]))
        return vr

    def starts(self):
        out = [0.0 if v.start is None else v.start for v in self.variables]
        for _, _, vals in self.hidden:
            out.extend(vals)
        return out

    def settable(self):
        return [SETTABLE_MODES.get((v.causality, v.variability), 0) for v in self.variables]

    def index(self, name):
        """1-based index in ``ModelVariables`` of the variable ``name``."""
        for i, v in enumerate(self.variables):
            if v.name == name:
                return i + 1
        raise KeyError(name)


def _num(v):
    v = float(v)
    return repr(v + 0.0 if v == 0 else v)  # no "-0.0"


def c_array(ctype, name, values, fmt=_num):
    """A ``static const`` C array (one element at least: C has no empty arrays)."""
    vals = ", ".join(fmt(v) for v in values) if len(values) else "0"
    return f"static const {ctype} {name}[{max(len(values), 1)}] = {{{vals}}};"


def guid_of(*texts):
    """A GUID from the hash of the texts (the same sources give the same GUID)."""
    h = hashlib.sha256("\0".join(texts).encode()).hexdigest()
    return "{" + str(uuid.UUID(h[:32])) + "}"


def model_description_xml(table, *, model_name, model_identifier, guid, description, step_size, stop_time,
                          source_files, tolerance=None, variable_step=True, model_exchange=False,
                          generation_tool="workbench"):
    """``modelDescription.xml`` (FMI 2.0: Co-Simulation, and Model Exchange with ``model_exchange``) of the table."""
    units = sorted({v.unit for v in table.variables if v.unit})
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(model_name)} guid="{guid}"',
             f'  description={quoteattr(description)} generationTool={quoteattr(generation_tool)}',
             '  variableNamingConvention="structured" numberOfEventIndicators="0">']
    files = [f'      <File name="{f}"/>' for f in source_files]
    if model_exchange:
        lines += [f'  <ModelExchange modelIdentifier="{model_identifier}" completedIntegratorStepNotNeeded="true"',
                  '    canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"',
                  '    canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="false">',
                  '    <SourceFiles>', *files, '    </SourceFiles>', '  </ModelExchange>']
    lines += [f'  <CoSimulation modelIdentifier="{model_identifier}" canHandleVariableCommunicationStepSize='
             + ('"true"' if variable_step else '"false"'),
             '    canInterpolateInputs="false" maxOutputDerivativeOrder="0" canGetAndSetFMUstate="true"',
             '    canSerializeFMUstate="true" providesDirectionalDerivative="false"'
             ' canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="false">',
             '    <SourceFiles>', *files, '    </SourceFiles>', '  </CoSimulation>']
    if units:
        lines.append('  <UnitDefinitions>')
        lines += [f'    <Unit name={quoteattr(u)}/>' for u in units]
        lines.append('  </UnitDefinitions>')
    lines += ['  <LogCategories>', '    <Category name="logStatusError" description="Errors"/>',
              '    <Category name="logAll" description="Everything else"/>', '  </LogCategories>']
    tol = f' tolerance="{_num(tolerance)}"' if tolerance else ""
    lines.append(f'  <DefaultExperiment startTime="0.0" stopTime="{_num(stop_time)}" stepSize="{_num(step_size)}"{tol}/>')
    lines.append('  <ModelVariables>')
    for i, v in enumerate(table.variables):
        attrs = f'name={quoteattr(v.name)} valueReference="{v.vr}"'
        if v.description:
            attrs += f' description={quoteattr(v.description)}'
        attrs += f' causality="{v.causality}" variability="{v.variability}"'
        if v.initial:
            attrs += f' initial="{v.initial}"'
        real = ""
        if v.derivative:
            real += f' derivative="{table.index(v.derivative)}"'
        if v.unit:
            real += f' unit={quoteattr(v.unit)}'
        if v.start is not None:
            real += f' start="{_num(v.start)}"'
        lines.append(f'    <!-- index {i + 1} -->')
        lines.append(f'    <ScalarVariable {attrs}>')
        lines.append(f'      <Real{real}/>')
        lines.append('    </ScalarVariable>')
    lines.append('  </ModelVariables>')
    lines.append('  <ModelStructure>')
    outs = [(i + 1, v) for i, v in enumerate(table.variables) if v.causality == "output"]
    if outs:
        lines.append('    <Outputs>')
        for i, v in outs:
            dep = " ".join(str(table.index(n)) for n in v.depends)
            lines.append(f'      <Unknown index="{i}" dependencies="{dep}"/>')
        lines.append('    </Outputs>')
    ders = [(i + 1, v) for i, v in enumerate(table.variables) if v.derivative]
    if ders:
        lines.append('    <Derivatives>')
        for i, v in ders:
            dep = " ".join(str(table.index(n)) for n in v.depends)
            lines.append(f'      <Unknown index="{i}" dependencies="{dep}"/>')
        lines.append('    </Derivatives>')
    if outs or ders:
        init = sorted([(i, v) for i, v in outs + ders if v.initial in (None, "calculated", "approx")], key=lambda iv: iv[0])
        if init:
            lines.append('    <InitialUnknowns>')
            for i, v in init:  # no dependencies attribute: depends on any input and parameter
                lines.append(f'      <Unknown index="{i}"/>')
            lines.append('    </InitialUnknowns>')
    lines.append('  </ModelStructure>')
    lines.append('</fmiModelDescription>')
    return "\n".join(lines) + "\n"


def build_description_xml(model_identifier, source_files):
    """``sources/buildDescription.xml`` (the FMI 3.0 schema FMPy rebuilds FMI 2.0 FMUs from)."""
    files = "\n".join(f'      <SourceFile name="{f}"/>' for f in source_files)
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiBuildDescription fmiVersion="3.0">\n'
            f'  <BuildConfiguration modelIdentifier="{model_identifier}">\n    <SourceFileSet language="C99">\n'
            f'{files}\n    </SourceFileSet>\n  </BuildConfiguration>\n</fmiBuildDescription>\n')


def config_header(table, *, model_identifier, guid, defines, extra=""):
    """``config.h``: the table's sizes, start values and settable modes, and the model's constants."""
    out = [f"/* config.h -- generated by the workbench from the FMU's variable table ({model_identifier}). */",
           "#ifndef WB_FMU_CONFIG_H", "#define WB_FMU_CONFIG_H", "",
           f'#define MODEL_IDENTIFIER_STR "{model_identifier}"', f'#define MODEL_GUID "{guid}"',
           f"#define N_DECLARED {table.n_declared}", f"#define N_REALS {table.n_reals}", ""]
    out += [f"#define {k} {v}" for k, v in defines.items()]
    out += ["", "/* start values of every Real, by value reference (declared, then hidden) */",
            c_array("double", "START", table.starts()),
            "/* the glue's modes (1 instantiated, 2 initialization, 4 step) in which each variable may be set */",
            c_array("unsigned char", "SETTABLE", table.settable(), fmt=str), ""]
    hid = ", ".join(f"{n}[{s}]" for n, s, _ in table.hidden)
    out += [f"/* hidden slots after the {table.n_declared} declared variables: {hid or 'none'} */", extra,
            "#endif", ""]
    return "\n".join(out)
