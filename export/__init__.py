"""pirlhfi.export: ONNX export and check, quantizer, integer reference, C codegen, SIL/PIL."""
