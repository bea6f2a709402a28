"""The FCEV powertrain models (pure: no I/O beyond reading the shipped presets and cycles)."""
