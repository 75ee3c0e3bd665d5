"""Harnesses that run the C firmware against the golden model: the C controller (host, cffi),
lock-step, software in the loop, processor in the loop (emulated Cortex-M4), cycle estimates
and the latency budget."""

__all__ = ["c_controller", "cycles", "latency", "lockstep", "pil", "pil_actor", "pil_isr", "sil"]
