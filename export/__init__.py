"""pirlhfi.export: the actor to ONNX (checked by onnxruntime) and to fixed-point C, and the
harnesses that run the C against the golden model.

What a user imports: ``export_run`` (export), ``policies`` (make_policy, every spec),
``quantize``, ``codegen``, ``cfg_codegen`` (the controller cfg as C), ``sizing`` (the
budget-sized actor), ``firmware`` (where the C lives) and ``harness`` (C controller, lock-step,
SIL, PIL, cycles, latency).
"""

__all__ = ["cfg_codegen", "codegen", "export_run", "firmware", "harness", "policies", "quantize"]
__all__ += ["sizing"]
