"""Sequences: the poses of a calibration or verification, as plain TOML data files in sequences/.

A sequence is data that the runner interprets (Bluesky's plan-as-data): a name, a description, a
purpose and the poses in order as [inclination_deg, toolface_deg, azimuth_deg]. The file's SHA-256
goes into every certificate, so a certificate names exactly the poses it was made from.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rig.calibration.procedure import Measurements
from rig.errors import RigError
from rig.resources import data_dir

PURPOSES = ("calibration", "verification")


class SequenceError(RigError, ValueError):
    """A sequence file that cannot be used; the message names the file and what to fix."""
    code = "sequence_invalid"
    reason_param = True


@dataclass(frozen=True)
class Pose:
    position: int  # 1-based, as in the paper's Table 1
    inclination_deg: float
    toolface_deg: float
    azimuth_deg: float = 0.0


@dataclass(frozen=True)
class Sequence:
    name: str
    description: str
    purpose: str
    poses: tuple[Pose, ...]
    sha256: str
    source: str = ""

    @property
    def inclinations_deg(self) -> np.ndarray:
        return np.array([pose.inclination_deg for pose in self.poses])

    @property
    def toolfaces_deg(self) -> np.ndarray:
        return np.array([pose.toolface_deg for pose in self.poses])

    @property
    def azimuths_deg(self) -> np.ndarray:
        return np.array([pose.azimuth_deg for pose in self.poses])

    def measurements(self, gravity, field_nT=None, temperature_c=None) -> Measurements:
        """Mean readings taken at these poses (simulated, or from a file), as the calibration procedure takes them."""
        return Measurements([pose.position for pose in self.poses], self.inclinations_deg, self.toolfaces_deg,
                            np.asarray(gravity, dtype=float), azimuth_deg=self.azimuths_deg, field_nT=field_nT,
                            temperature_c=temperature_c)

    def summary(self) -> dict:
        return {"name": self.name, "purpose": self.purpose, "poses": len(self.poses),
                "description": self.description, "sha256": self.sha256}

    def to_dict(self) -> dict:
        return {**self.summary(), "source": self.source,
                "pose_list": [[p.position, p.inclination_deg, p.toolface_deg, p.azimuth_deg] for p in self.poses]}


def __getattr__(name: str):
    """SEQUENCES_DIR: the shipped sequences (rig.resources.data_dir), looked up when asked for, so that a
    broken installation is a one-line error of the command that needs a sequence, not of every import."""
    if name == "SEQUENCES_DIR":
        return data_dir("sequences")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def search_path() -> list[Path]:
    """The shipped sequences/ (a checkout's, or the installed copy), then any folders in
    RIG_SEQUENCES_PATH (os.pathsep separated)."""
    extra = [Path(p) for p in os.environ.get("RIG_SEQUENCES_PATH", "").split(os.pathsep) if p]
    return [data_dir("sequences"), *extra]


def available() -> dict[str, Path]:
    found: dict[str, Path] = {}
    for folder in search_path():
        if folder.is_dir():
            for path in sorted(folder.glob("*.toml")):
                found.setdefault(path.stem, path)
    return found


def load(name_or_path: str | os.PathLike) -> Sequence:
    """A sequence by name (from the search path) or by the path of a .toml file."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" and candidate.exists():
        return parse(candidate.read_bytes(), str(candidate))
    path = available().get(str(name_or_path))
    if path is None:
        raise SequenceError(
            f"no sequence named {str(name_or_path)!r}; `rig sequences` lists them: {', '.join(available())}"
        )
    return parse(path.read_bytes(), str(path))


def load_named(name: str) -> Sequence:
    """A sequence by its bare name only, never a path: what a request from the network may name.

    Anything that is not a name on the search path is "unknown sequence", whether or not some file of
    that name exists, so no answer tells a caller about the server's files.
    """
    from rig.plans.procedures import is_name

    path = available().get(name) if is_name(name) else None
    if path is None:
        raise SequenceError(f"unknown sequence {str(name)[:100]!r}; known sequences: {', '.join(available())}")
    return parse(path.read_bytes(), path.stem)


def parse(content: bytes, origin: str = "<sequence>") -> Sequence:
    """Parse and validate a sequence file's bytes. Errors name the file and the position.

    Parsed sequences are kept by their bytes (a Sequence is immutable): the API builds a run's plan for
    every GET of the run, and parsing the TOML again each time was most of that request's work. The file
    is still read each time, so an edited file is parsed afresh.
    """
    return _parse_cached(bytes(content), origin)


@functools.lru_cache(maxsize=64)
def _parse_cached(content: bytes, origin: str) -> Sequence:
    try:
        data = tomllib.loads(content.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise SequenceError(f"{origin}: not valid TOML: {error}") from None
    name = data.get("name")
    if not isinstance(name, str) or not name.strip():
        raise SequenceError(f"{origin}: needs a 'name' (a non-empty string)")
    purpose = data.get("purpose", "calibration")
    if purpose not in PURPOSES:
        raise SequenceError(f"{origin}: 'purpose' must be one of {', '.join(PURPOSES)}, not {purpose!r}")
    raw_poses = data.get("poses")
    if not isinstance(raw_poses, list) or not raw_poses:
        raise SequenceError(f"{origin}: has no poses; give 'poses' as a list of [inclination_deg, toolface_deg, azimuth_deg]")
    poses = []
    seen: dict[tuple[float, float, float], int] = {}
    for position, raw in enumerate(raw_poses, start=1):
        pose = _parse_pose(raw, position, origin)
        key = (pose.inclination_deg, pose.toolface_deg, pose.azimuth_deg)
        if key in seen:
            raise SequenceError(f"{origin}: position {position} repeats position {seen[key]} {list(key)}; remove one")
        seen[key] = position
        poses.append(pose)
    return Sequence(name, str(data.get("description", "")), purpose, tuple(poses),
                    hashlib.sha256(content).hexdigest(), str(data.get("source", "")))


def _parse_pose(raw, position: int, origin: str) -> Pose:
    where = f"{origin}: position {position}"
    if not isinstance(raw, list) or len(raw) not in (2, 3):
        raise SequenceError(f"{where}: a pose is [inclination_deg, toolface_deg] or [.., .., azimuth_deg], not {raw!r}")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and _finite(v) for v in raw):
        raise SequenceError(f"{where}: every angle must be a finite number, not {raw!r}")
    inclination, toolface, azimuth = (float(v) for v in (*raw, 0.0)[:3])
    if not -90.0 <= inclination <= 90.0:
        raise SequenceError(f"{where}: inclination {inclination}° is outside −90°..+90°")
    for label, value in (("toolface", toolface), ("azimuth", azimuth)):
        if not 0.0 <= value < 360.0:
            raise SequenceError(f"{where}: {label} {value}° is outside 0°..360° (360 is written 0)")
    return Pose(position, inclination, toolface, azimuth)


def _finite(value: int | float) -> bool:
    """A finite angle; TOML integers can be too big for a float (math.isfinite would raise OverflowError)."""
    return abs(value) < 1e300 if isinstance(value, int) else math.isfinite(value)


def fibonacci_sphere_angles(count: int) -> list[tuple[float, float]]:
    """Stand angles (inclination_deg, toolface_deg) of ``count`` gravity directions spread evenly.

    A Fibonacci lattice, turned by the golden angle so that no two poses share an axis value (a
    symmetric set such as an icosahedron has too few distinct values to determine eq. 5's fifth
    power). This is how the files yan2017-sphere-12/24/48 were made, rounded to 0.01°.
    """
    golden_angle = math.pi * (3.0 - math.sqrt(5.0))
    angles = []
    for i in range(count):
        down = 1.0 - 2.0 * (i + 0.5) / count  # −sin θ, the normalised Gy
        around = golden_angle * i + 0.5
        inclination = math.degrees(math.asin(-down))
        toolface = math.degrees(around) % 360.0
        angles.append((round(inclination, 2), round(toolface, 2) % 360.0))
    return angles
