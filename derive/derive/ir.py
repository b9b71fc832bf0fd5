"""The IR document (docs/ir-schema.md): every function specification
(`ir_specs`) lowered (`ir_lower`) or fused (`ir_fuse`) into straight-line
code, and its deterministic JSON text. Proof obligation P8 (the IR, parsed
back from that text, equals the expressions it was made from) is in
`obligations`, beside P1..P7."""

from __future__ import annotations

import json

from .ir_fuse import fuse_functions
from .ir_lower import IrError, build_function
from .ir_specs import FunctionSpec, function_specs

SCHEMA = "nh3d-ir/1"


def build_ir(
    sources_sha256: str,
    specs: list[FunctionSpec] | None = None,
    toolchain: dict[str, str] | None = None,
) -> dict:
    """The IR document; `toolchain` (certificate.toolchain()) records the versions
    that produced it (optional only for tests that build an IR in-process)."""
    specs = specs if specs is not None else function_specs()
    built: dict[str, dict] = {}
    for s in specs:
        if s.fuse:
            missing = [n for n in s.fuse if n not in built]
            if missing:
                raise IrError(f"{s.name} fuses {missing}, which must come before it")
            built[s.name] = fuse_functions(s, [built[n] for n in s.fuse])
        else:
            built[s.name] = build_function(s)
    doc = {
        "schema": SCHEMA,
        "generator": "python -m derive emit",
        "sources_sha256": sources_sha256,
    }
    if toolchain is not None:
        doc["toolchain"] = dict(toolchain)
    doc["functions"] = [built[s.name] for s in specs]
    return doc


def dumps(ir: dict) -> str:
    """Deterministic, diff-friendly JSON: one binding per line."""
    c = lambda v: json.dumps(v, separators=(", ", ": "), ensure_ascii=True)  # noqa: E731
    out = ["{"]
    out.append(f'  "schema": {c(ir["schema"])},')
    out.append(f'  "generator": {c(ir["generator"])},')
    out.append(f'  "sources_sha256": {c(ir["sources_sha256"])},')
    if "toolchain" in ir:
        out.append(f'  "toolchain": {c(ir["toolchain"])},')
    out.append('  "functions": [')
    for i, f in enumerate(ir["functions"]):
        out.append("    {")
        for key in ("name", "summary", "doc", "equations", "inputs", "outputs"):
            out.append(f'      "{key}": {c(f[key])},')
        for key in ("body", "results"):
            out.append(f'      "{key}": [')
            rows = f[key]
            for j, row in enumerate(rows):
                out.append("        " + c(row) + ("," if j + 1 < len(rows) else ""))
            out.append("      ],")
        if "merges" in f:
            out.append('      "merges": [')
            rows = f["merges"]
            for j, row in enumerate(rows):
                out.append("        " + c(row) + ("," if j + 1 < len(rows) else ""))
            out.append("      ],")
        out.append(f'      "op_counts": {c(f["op_counts"])}')
        out.append("    }" + ("," if i + 1 < len(ir["functions"]) else ""))
    out.append("  ]")
    out.append("}")
    return "\n".join(out) + "\n"
