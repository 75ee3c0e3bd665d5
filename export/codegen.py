"""Deterministic C99 codegen of a quantized actor: ``<prefix>_weights.h`` and ``<prefix>_weights.c``.

The output depends only on the quantized model and the strings passed in (no timestamps, no
paths), so the same model gives byte-identical files. The .c holds static const arrays (weights
int16, rows zero-padded to an even stride, in blocks of BLOCK_ROWS rows interleaved by int16
pairs for the SMLAD kernel: ``interleave_rows``; see firmware_c/include/fw_mlp.h; 4-byte
aligned) and one ``const fw_mlp_model_t <prefix>_model``; the .h carries the
model hash, the generator version, how the model was made and the Q-format of every layer, plus a
``/* cffi-begin */`` block (sizes and the model declaration) for the cffi harness.
"""

from __future__ import annotations

import hashlib
import re
import textwrap

import numpy as np

from pirlhfi import __version__
from pirlhfi.export.quantize import Quantized
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.fw_ref import mlp

CODEGEN_VERSION = 3  # 2: block-interleaved weight rows; 3: rounding term folded into the bias
GENERATOR = f"pirlhfi {__version__}, fw_mlp codegen {CODEGEN_VERSION}"
_PREFIX = re.compile(r"[a-z_][a-z0-9_]{0,30}")


def model_sha256(model: mlp.MlpModel) -> str:
    """sha256 (hex) of the quantized model: every field's name, then its values as int64 LE."""
    h = hashlib.sha256()
    for name, value in zip(model._fields, model, strict=True):
        h.update(name.encode() + b"=")
        h.update(np.asarray(value, dtype="<i8").tobytes())
    return h.hexdigest()


BLOCK_ROWS = 4  # rows per interleaved weight block: FW_MLP_BLOCK_ROWS of fw_mlp.h


def interleave_rows(w: np.ndarray, n_out: int, stride: int) -> np.ndarray:
    """Row-major int16 [n_out][stride] weights -> the C layout of fw_mlp.h: blocks of
    BLOCK_ROWS rows (the last one the n_out % BLOCK_ROWS rest), inside a block of R rows pair k
    of row i at int16 offset 2 (k R + i) from the block start (CMSIS-NN-style reordering: one
    run of loads feeds R accumulators)."""
    rows = np.asarray(w).reshape(n_out, stride // 2, 2)
    blocks = [
        rows[r0 : r0 + BLOCK_ROWS].transpose(1, 0, 2).ravel() for r0 in range(0, n_out, BLOCK_ROWS)
    ]
    return np.concatenate(blocks) if blocks else np.zeros(0, dtype=np.asarray(w).dtype)


def deinterleave_rows(w: np.ndarray, n_out: int, stride: int) -> np.ndarray:
    """The inverse of ``interleave_rows``: row-major [n_out * stride] again."""
    w = np.asarray(w)
    out = np.empty(n_out * stride, dtype=w.dtype)
    for r0 in range(0, n_out, BLOCK_ROWS):
        n = min(BLOCK_ROWS, n_out - r0)
        block = w[r0 * stride : (r0 + n) * stride].reshape(stride // 2, n, 2)
        out[r0 * stride : (r0 + n) * stride] = block.transpose(1, 0, 2).ravel()
    return out


def _array(ctype: str, name: str, values: np.ndarray, per_line: int = 12) -> str:
    """A static const C array, ``per_line`` numbers per line, right-aligned."""
    vals = [str(int(v)) for v in np.asarray(values).ravel()]
    width = max(len(v) for v in vals)
    lines = [
        "    " + ", ".join(v.rjust(width) for v in vals[k : k + per_line]) + ","
        for k in range(0, len(vals), per_line)
    ]
    body = "\n".join(lines)
    return f"static const {ctype} {name}[{len(vals)}] FW_MLP_ALIGN4 = {{\n{body}\n}};\n"


def format_lines(q: Quantized) -> list[str]:
    """Human-readable Q-format of every stage (shared by the header comment and the manifest)."""
    m = q.model
    n_layers = len(m.sizes) - 1
    lines = [
        "input: int16 entry j in LSBs of in_lsb[j] SI units, clamped to [in_lo[j], in_hi[j]]",
        "  in_lsb = [" + ", ".join(repr(v) for v in q.in_lsb) + "]",
        "  normalization (obs - mean) / scale and in_lsb folded into layer 1 (input Q0)",
    ]
    for li in range(n_layers):
        p = q.proof[li]
        fw = q.weight_frac[li]
        fa, fo = q.act_frac[li], q.act_frac[li + 1]
        fw_txt = f"Q{min(fw)}" if min(fw) == max(fw) else f"Q{min(fw)}..Q{max(fw)} per row"
        kind = "ReLU" if li < n_layers - 1 else "tanh input"
        lines.append(
            f"layer {li + 1}: {m.sizes[li]} -> {m.sizes[li + 1]}, input Q{fa}, weights int16 "
            f"{fw_txt}, accumulator int{p.acc_bits} (bound {p.abs_bound}, headroom "
            f"{p.headroom_bits} bits vs int32), output int16 Q{fo} ({kind})"
        )
    lines += [
        f"tanh: Q{q.opts.tanh_in_frac} -> Q15, {len(m.tanh_table)} entries, step "
        f"2^-{q.opts.tanh_in_frac - m.tanh_frac_bits}, linear interpolation",
        f"output: int32 dV_h in LSBs of {q.opts.out_lsb!r} V = rshift_round(y_Q15 * "
        f"{m.out_mul}, {m.out_shift}), |dV_h| <= {m.out_max} LSB (dv_max {q.dv_max!r} V)",
    ]
    return lines


def render_header(q: Quantized, prefix: str, source_sha256: str, made: str) -> str:
    """The ``<prefix>_weights.h`` text."""
    m = q.model
    guard = f"{prefix.upper()}_WEIGHTS_H"
    up = prefix.upper()
    comment = [
        f"{prefix}_weights.h - generated by `pirlhfi export`; do not edit.",
        "",
        f"generator: {GENERATOR}",
        f"source sha256: {source_sha256}",
        f"model sha256: {model_sha256(m)} (quantized tensors)",
        f"made: {made}",
        "layers: " + " -> ".join(str(int(s)) for s in m.sizes),
        "",
        *format_lines(q),
        "",
        "Weight layout: rows of stride = n_in rounded up to even int16 (pad column 0), in",
        f"blocks of {BLOCK_ROWS} rows interleaved by int16 pairs (fw_mlp.h), arrays 4-byte",
        "aligned (packed int16 pairs for SMLAD).",
    ]
    wrapped = [w for c in comment for w in (textwrap.wrap(c, 95, subsequent_indent="    ") or [""])]
    text = "/*\n" + "".join(f" * {c}".rstrip() + "\n" for c in wrapped) + " */\n"
    text += f'#ifndef {guard}\n#define {guard}\n\n#include "fw_mlp.h"\n\n'
    text += f'#define {up}_MODEL_SHA256 "{model_sha256(m)}"\n\n'
    text += "/* cffi-begin */\n"
    text += f"#define {up}_N_IN {int(m.sizes[0])}\n"
    text += f"#define {up}_N_OUT {int(m.sizes[-1])}\n"
    text += f"#define {up}_SCRATCH_LEN {mlp.scratch_len(m.sizes)}\n"
    text += f"extern const fw_mlp_model_t {prefix}_model;\n"
    text += "/* cffi-end */\n\n"
    text += f"#endif /* {guard} */\n"
    return text


def render_source(q: Quantized, prefix: str) -> str:
    """The ``<prefix>_weights.c`` text."""
    m = q.model
    n_layers = len(m.sizes) - 1
    parts = [
        f"/* {prefix}_weights.c - generated by `pirlhfi export`; do not edit.\n"
        f" * model sha256: {model_sha256(m)}\n * formats: {prefix}_weights.h */\n",
        f'#include "{prefix}_weights.h"\n',
    ]
    rows = []
    for li in range(n_layers):
        n_in, n_out, stride = int(m.sizes[li]), int(m.sizes[li + 1]), int(m.stride[li])
        w0, b0 = int(m.w_off[li]), int(m.b_off[li])
        k = li + 1
        parts.append(
            f"/* layer {k}: weights [{n_out}][{stride}] in blocks of {BLOCK_ROWS} rows "
            "interleaved by pairs, Q per row in the header */"
        )
        w = interleave_rows(m.w[w0 : w0 + n_out * stride], n_out, stride)
        parts.append(_array("int16_t", f"{prefix}_w{k}", w, 2 * BLOCK_ROWS))
        parts.append(_array("int32_t", f"{prefix}_b{k}", m.b[b0 : b0 + n_out], 8))
        parts.append(_array("uint8_t", f"{prefix}_shift{k}", m.shift[b0 : b0 + n_out], 16))
        rows.append(
            f"    {{.n_in = {n_in}u, .n_out = {n_out}u, .stride = {stride}u, "
            f".acc64 = {int(m.acc64[li])}u, .relu = {1 if li < n_layers - 1 else 0}u,\n"
            f"     .w = {prefix}_w{k}, .b = {prefix}_b{k}, .shift = {prefix}_shift{k}}},"
        )
    parts.append(_array("int16_t", f"{prefix}_in_lo", m.in_lo))
    parts.append(_array("int16_t", f"{prefix}_in_hi", m.in_hi))
    parts.append("/* tanh: Q15 values at |z| = k * table step */")
    parts.append(_array("int16_t", f"{prefix}_tanh", m.tanh_table, 10))
    parts.append(
        f"static const fw_mlp_layer_t {prefix}_layers[{n_layers}] = {{\n"
        + "\n".join(rows)
        + "\n};\n"
    )
    widest = int(np.max(m.sizes))
    parts.append(
        f"const fw_mlp_model_t {prefix}_model = {{\n"
        f"    .n_layers = {n_layers}u,\n"
        f"    .n_in = {int(m.sizes[0])}u,\n"
        f"    .n_out = {int(m.sizes[-1])}u,\n"
        f"    .widest = {widest}u,\n"
        f"    .layers = {prefix}_layers,\n"
        f"    .in_lo = {prefix}_in_lo,\n"
        f"    .in_hi = {prefix}_in_hi,\n"
        f"    .tanh_table = {prefix}_tanh,\n"
        f"    .tanh_len = {len(m.tanh_table)}u,\n"
        f"    .tanh_frac_bits = {m.tanh_frac_bits}u,\n"
        f"    .out_shift = {m.out_shift}u,\n"
        f"    .out_mul = {m.out_mul},\n"
        f"    .out_max = {m.out_max},\n"
        "};\n"
    )
    return "\n".join(parts)


def check_prefix(prefix: str) -> None:
    """The C name prefix must be a lower-case identifier of at most 31 characters."""
    if not _PREFIX.fullmatch(prefix):
        raise ParameterError(f"prefix must be a lower-case C identifier (max 31), got {prefix!r}")


def generate(q: Quantized, prefix: str, source_sha256: str, made: str) -> dict[str, str]:
    """File name -> text of the generated weights (``<prefix>_weights.h`` and ``.c``)."""
    check_prefix(prefix)
    return {
        f"{prefix}_weights.h": render_header(q, prefix, source_sha256, made),
        f"{prefix}_weights.c": render_source(q, prefix),
    }
