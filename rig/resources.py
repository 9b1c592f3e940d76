"""Where rig finds what it ships, and whether it runs from a checkout: one answer for a checkout and a wheel.

The data folders sequences/ and procedures/ stay top-level in the repository (the layout the project
asks for: data beside the code, not inside it). The wheel carries them as the data-only package
`rig_data` (`rig_data/sequences/*.toml`, `rig_data/procedures/*.toml`; setup.py maps the folders
there, docs/deploy.md says why), so an installed rig reads the very same files. `data_dir(name)`
hides the difference: in a checkout it is the repository's folder (edits show at once, also when
the checkout was never installed), installed it is the package's folder in site-packages.

Data that lives inside a package (the register maps and command sets in rig/stand/maps, the UI in
server/static, probe formats in rig/probe/formats) is found beside its module with
`Path(__file__).parent`, which is the same in both cases and needs nothing here.

`checkout_root()` also decides where the default database goes: at the repository root in a
checkout, in the working directory when installed, never inside the installation.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import rig
from rig.errors import ErrorKind, InvalidInput, RigError

#: The folders shipped as rig_data.<name>; setup.py maps each from the repository's top level.
DATA_FOLDERS = ("sequences", "procedures")
#: The file that marks the repository root of a checkout (an installation never has one beside rig/).
CHECKOUT_MARKER = "pyproject.toml"


class DataFolderMissing(RigError, FileNotFoundError):
    """A shipped data folder is not where it should be: a broken installation or checkout."""
    error_kind = ErrorKind.NOT_FOUND


def checkout_root() -> Path | None:
    """The repository root when rig runs from a checkout (installed editable or not at all), else None."""
    root = Path(rig.__file__).resolve().parents[1]
    if (root / CHECKOUT_MARKER).is_file() and (root / "rig" / "__init__.py").is_file():
        return root
    return None


def data_dir(name: str) -> Path:
    """The shipped data folder `name` ("sequences", "procedures"): the checkout's, else the installed one.

    Raises DataFolderMissing (saying what to do) when neither exists, rather than returning a folder
    that silently lists nothing, which is how an installation without its data first showed itself.
    """
    if name not in DATA_FOLDERS:
        raise InvalidInput(f"unknown data folder {name!r}; shipped ones are {', '.join(DATA_FOLDERS)}")
    root = checkout_root()
    if root is not None:
        folder = root / name
        if folder.is_dir():
            return folder
        raise DataFolderMissing(f"the checkout at {root} has no {name}/ folder; restore it from git")
    spec = importlib.util.find_spec(f"rig_data.{name}")
    locations = list(spec.submodule_search_locations or []) if spec else []
    for location in locations:
        if Path(location).is_dir():
            return Path(location)
    raise DataFolderMissing(f"the installed rig has no {name} data (package rig_data.{name}); "
                            "reinstall it from a wheel built with its data: pip install --force-reinstall rig-*.whl")
