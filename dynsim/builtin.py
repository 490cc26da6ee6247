"""The built-in example scenes shipped in ``dynsim/scenes/``."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from .scene import Scene


def scene_dir() -> Path:
    return Path(str(resources.files("dynsim") / "scenes"))


def names() -> list[str]:
    return sorted(p.stem for p in scene_dir().glob("*.toml"))


def path(name: str) -> Path:
    return scene_dir() / f"{name}.toml"


def describe(name: str) -> str:
    data = tomllib.loads(path(name).read_text())
    meta = data.get("scene", {})
    return f"{meta.get('description', '')} [{data.get('analysis', {}).get('kind', 'quasistatic')}]"


def load(name_or_path: str | Path) -> Scene:
    """A built-in scene by name, or a scene file by path."""
    p = Path(name_or_path)
    if not p.exists() and str(name_or_path) in names():
        p = path(str(name_or_path))
    return Scene.from_toml(p)
