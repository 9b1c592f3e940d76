"""Packaging that pyproject.toml cannot say alone: the top-level data folders as the package rig_data.

Why this file: sequences/ and procedures/ stay top-level in the repository, yet an installed rig must
find them. They ship as package data of a data-only package `rig_data` (rig_data.sequences,
rig_data.procedures), mapped onto the folders with package_dir, so the wheel holds
rig_data/sequences/*.toml beside rig/ and rig.resources.data_dir() finds them with importlib.
pyproject.toml can either find packages or list them, not both, and listing every rig and server
package by hand would lose the next one somebody adds; so the packages are found here and the data
packages added. `[tool.setuptools.data-files]` was not used: it installs outside site-packages
(under the environment's prefix), where no import finds it. Everything else (metadata, dependencies,
package-data globs) stays in pyproject.toml.
"""

from setuptools import find_namespace_packages, setup

#: Top-level folders of the repository shipped as rig_data.<name> (rig/resources.py DATA_FOLDERS).
DATA_FOLDERS = ("sequences", "procedures")

setup(
    packages=find_namespace_packages(include=["rig", "rig.*", "server", "server.*"])
    + [f"rig_data.{name}" for name in DATA_FOLDERS],
    package_dir={f"rig_data.{name}": name for name in DATA_FOLDERS},
)
