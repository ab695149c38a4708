"""Where the URDF and the presets live, in a checkout and after a plain ``pip install .``.

The wheel carries ``assets/`` and ``presets/`` inside the package as ``haptic_model/_data/``;
a source checkout (or an editable install) has them at the repository's top level.
"""

from __future__ import annotations

from pathlib import Path

_PKG = Path(__file__).resolve().parent


def _data_dir(name: str) -> Path:
    for candidate in (_PKG / "_data" / name, _PKG.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(
        f"haptic-lab data folder {name!r} not found (looked in {_PKG / '_data'} and {_PKG.parent})"
    )


def assets_dir() -> Path:
    """Folder holding ``phantom.urdf``."""
    return _data_dir("assets")


def presets_dir() -> Path:
    """Folder holding the bundled ``*.toml`` presets."""
    return _data_dir("presets")


def urdf_path() -> Path:
    """Path of ``assets/phantom.urdf``."""
    return assets_dir() / "phantom.urdf"
