"""Build the closed loop's two FMUs and its SSP file.

    python examples/closed_loop/build_loop.py [--out dist/closed_loop]

writes ``TorCreep.fmu`` (one wheel, from this repository's ``build_fmu.py``),
``Wheelset.fmu`` (``torcreep_wheelset.py`` beside this file) and
``ClosedLoop.ssp``: the two FMUs connected in an SSP 1.0 package (System
Structure and Parameterization), run by ``run_ecos.py``.
"""

from __future__ import annotations

import argparse
import sys
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]

#: TorCreep wheel[1] input <- Wheelset output, and Wheelset input <- TorCreep output
CONNECTIONS = (
    ("wheelset", "cx", "rail", "wheel[1].cx"),
    ("wheelset", "speed", "rail", "wheel[1].v"),
    ("wheelset", "x", "rail", "wheel[1].x"),
    ("rail", "wheel[1].Fx", "wheelset", "Fx"),
)
#: the stiffness connection, made when the TorCreep FMU has the output
STIFFNESS = ("rail", "wheel[1].dFx_dcx", "wheelset", "dFx_dcx")
#: name of the SSP parameter set of every component (ecos applies a set only when named:
#: ``ecos simulate --parameterSet closed_loop``)
PARAMETER_SET = "closed_loop"


def build_fmus(out: Path | str) -> tuple[Path, Path]:
    """Build ``TorCreep.fmu`` (1 wheel) and ``Wheelset.fmu`` into ``out``; return both paths."""
    from pythonfmu import FmuBuilder

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sys.path.insert(0, str(ROOT))
    try:
        import build_fmu
    finally:
        sys.path.remove(str(ROOT))
    rail = build_fmu.build(1, out / "TorCreep.fmu")
    wheelset = FmuBuilder.build_FMU(HERE / "torcreep_wheelset.py", dest=out / "Wheelset.fmu",
                                    canGetAndSetFMUstate=True, canSerializeFMUstate=True)
    return Path(rail), Path(wheelset)


def has_variable(fmu: Path | str, name: str) -> bool:
    """True if the FMU's modelDescription.xml declares a variable ``name``."""
    from fmpy import read_model_description

    return any(v.name == name for v in read_model_description(str(fmu)).modelVariables)


def _kind(value) -> str:
    return "Boolean" if isinstance(value, bool) else "Integer" if isinstance(value, int) else \
        "String" if isinstance(value, str) else "Real"


def _ssv_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.17g}"
    return str(value)


def system_structure(parameters: dict[str, dict], stiffness: bool, stop_time: float) -> str:
    """The SystemStructure.ssd text: the two components, their connections and parameters.

    ``parameters`` maps a component ("rail", "wheelset") to {variable: value};
    they are written as one inline parameter set per component, all named
    :data:`PARAMETER_SET`. ``stiffness``
    adds the connection rail.wheel[1].dFx_dcx -> wheelset.dFx_dcx.
    """
    connections = CONNECTIONS + ((STIFFNESS,) if stiffness else ())
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<ssd:SystemStructureDescription version="1.0" name="ClosedLoop"',
             '    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"',
             '    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"',
             '    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">',
             ('  <ssd:System name="ClosedLoop" description="One driven wheel (Wheelset) on one '
             'rail (TorCreep): Jacobi coupling at a fixed step">'),
             '    <ssd:Elements>']
    for name, fmu in (("rail", "TorCreep"), ("wheelset", "Wheelset")):
        lines.append(f'      <ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" '
                     f'source="resources/{fmu}.fmu">')
        ends = sorted({(c[1], "output") for c in connections if c[0] == name}
                      | {(c[3], "input") for c in connections if c[2] == name})
        params = parameters.get(name, {})
        lines.append('        <ssd:Connectors>')
        for var, kind in ends:
            lines.append(f'          <ssd:Connector name={quoteattr(var)} kind="{kind}">'
                         '<ssc:Real/></ssd:Connector>')
        for var, value in params.items():
            lines.append(f'          <ssd:Connector name={quoteattr(var)} kind="parameter">'
                         f'<ssc:{_kind(value)}/></ssd:Connector>')
        lines.append('        </ssd:Connectors>')
        if params:
            lines += ['        <ssd:ParameterBindings>',
                      '          <ssd:ParameterBinding>',
                      '            <ssd:ParameterValues>',
                      f'              <ssv:ParameterSet version="1.0" name="{PARAMETER_SET}">',
                      '                <ssv:Parameters>']
            for var, value in params.items():
                lines.append(f'                  <ssv:Parameter name={quoteattr(var)}>'
                             f'<ssv:{_kind(value)} value={quoteattr(_ssv_value(value))}/>'
                             '</ssv:Parameter>')
            lines += ['                </ssv:Parameters>', '              </ssv:ParameterSet>',
                      '            </ssd:ParameterValues>', '          </ssd:ParameterBinding>',
                      '        </ssd:ParameterBindings>']
        lines.append('      </ssd:Component>')
    lines += ['    </ssd:Elements>', '    <ssd:Connections>']
    for a, va, b, vb in connections:
        lines.append(f'      <ssd:Connection startElement="{a}" startConnector={quoteattr(va)} '
                     f'endElement="{b}" endConnector={quoteattr(vb)}/>')
    lines += ['    </ssd:Connections>', '  </ssd:System>',
              f'  <ssd:DefaultExperiment startTime="0" stopTime="{stop_time:.17g}"/>',
              '</ssd:SystemStructureDescription>', '']
    return "\n".join(lines)


def write_ssp(path: Path | str, rail_fmu: Path | str, wheelset_fmu: Path | str,
              parameters: dict[str, dict] | None = None, stop_time: float = 4.0) -> Path:
    """Write the SSP package: SystemStructure.ssd and both FMUs under resources/.

    The stiffness connection is made when ``rail_fmu`` declares
    ``wheel[1].dFx_dcx``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ssd = system_structure(parameters or {}, has_variable(rail_fmu, STIFFNESS[1]), stop_time)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.write(rail_fmu, "resources/TorCreep.fmu")
        z.write(wheelset_fmu, "resources/Wheelset.fmu")
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(ROOT / "dist" / "closed_loop"), help="output folder")
    args = ap.parse_args(argv)
    rail, wheelset = build_fmus(args.out)
    ssp = write_ssp(Path(args.out) / "ClosedLoop.ssp", rail, wheelset)
    for p in (rail, wheelset, ssp):
        print(f"built {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
