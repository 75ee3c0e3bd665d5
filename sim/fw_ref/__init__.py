"""pirlhfi.sim.fw_ref: the golden fixed-point controller, one module per firmware .c file."""
