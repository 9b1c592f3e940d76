"""Calibration-stand automation for borehole survey probes."""

from importlib import metadata as _metadata


def _version() -> str:
    """rig's version, written in one place: pyproject.toml's [project] version.

    Installed, it is read from the distribution's metadata (importlib.metadata), which the wheel
    carries. In a checkout, installed editable or not at all, it is read from the checkout's own
    pyproject.toml: that is never older than the metadata an earlier install left, and it is the
    right answer even with another rig installed in the same environment.

    Every version rig reports comes from here: `rig --version`, /api/health, the runs' and
    certificates' software_version.
    """
    from rig.resources import CHECKOUT_MARKER, checkout_root  # rig.__file__ is set by now

    root = checkout_root()
    if root is not None:  # a checkout: its pyproject.toml is never older than the metadata an install left
        import tomllib

        try:
            return str(tomllib.loads((root / CHECKOUT_MARKER).read_text(encoding="utf-8"))["project"]["version"])
        except (OSError, ValueError, KeyError):
            pass
    try:
        return _metadata.version("rig")
    except _metadata.PackageNotFoundError:
        return "0+unknown"


__version__ = _version()
