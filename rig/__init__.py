"""Calibration-stand automation for borehole survey probes."""

__version__ = "0.1.0"
