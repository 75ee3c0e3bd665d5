"""pirlhfi: physics-informed RL for the HFI amplitude of encoderless 48 V PMSM drives."""

__version__ = "0.1.0"
