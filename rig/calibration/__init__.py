"""Pure calibration math: frames and angles, error models, least squares, sequences, a simulated probe.

No I/O here, and no knowledge of devices: the runner, the CLI and the simulator call into it.
"""
