"""pirlhfi.export: the actor to ONNX (checked by onnxruntime) and to fixed-point C.

What a user imports: ``export_run`` (export), ``policies`` (make_policy, every spec),
``quantize``, ``codegen``, ``sizing`` (the budget-sized actor) and ``latency`` (the actor's and
the ISR's cycle budget, through pirlhfi.verify's processor in the loop).
"""

__all__ = ["codegen", "export_run", "latency", "policies", "quantize", "random_actor", "sizing"]
