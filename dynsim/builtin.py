"""The built-in example scenes shipped in ``dynsim/scenes/``, and what a scene argument names.

A scene argument (``dynsim run SCENE``, :func:`load`) is a path if it ends in ``.toml`` or ``.json`` or is an
existing file, and otherwise the name of a built-in scene: a directory called ``vhb_step`` (say, the output
of ``dynsim run vhb_step --out vhb_step``) does not shadow the built-in ``vhb_step``. A ``.json`` file is a
``summary.json`` (its ``parameters`` rebuild the scene that produced it) or a scene as JSON.
"""

from __future__ import annotations

import json
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from .errors import SceneError
from .params import close_match_hint
from .scene import Scene, read_scene_text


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


def is_path(argument: str | Path) -> bool:
    """Whether a scene argument names a file (module docstring) rather than a built-in scene."""
    p = Path(argument)
    return isinstance(argument, Path) or p.suffix.lower() in (".toml", ".json") or p.is_file()


def load(name_or_path: str | Path) -> Scene:
    """A built-in scene by name, or a scene file (TOML, or JSON such as a ``summary.json``) by path."""
    return load_source(name_or_path)[0]


def load_source(argument: str | Path) -> tuple[Scene, dict[str, Any]]:
    """The scene an argument names and where it came from (``summary.json`` key ``provenance.source``).

    Returns
    -------
    scene : Scene
    source : dict
        ``kind`` (``builtin``, ``file`` or ``summary``), ``argument``, ``path`` (absolute) and ``text``: the
        scene file as given, or for a summary the TOML of the scene it rebuilt (:meth:`Scene.to_toml`).
    """
    if not is_path(argument):
        name = str(argument)
        if name not in names():
            raise SceneError("(scene)", name, "a scene file (.toml, .json) or a built-in scene: " + ", ".join(names()),
                             close_match_hint(name, names()) or "no such file or built-in scene")
        p = path(name)
        return Scene.from_toml(p), {"kind": "builtin", "argument": name, "path": str(p), "text": p.read_text()}
    p = Path(argument)
    source = {"argument": str(argument), "path": str(p.resolve())}
    if p.suffix.lower() != ".json":
        scene = Scene.from_toml(p)
        return scene, {"kind": "file", **source, "text": read_scene_text(p)}
    try:
        data = json.loads(read_scene_text(p))
    except json.JSONDecodeError as exc:
        raise SceneError("(file)", str(p), "valid JSON (a summary.json or a scene)", str(exc)) from None
    if isinstance(data, dict) and "parameters" in data:  # a summary.json: the scene that produced it
        scene = Scene.from_dict(data["parameters"])
        return scene, {"kind": "summary", **source, "text": scene.to_toml()}
    scene = Scene.from_dict(data)
    return scene, {"kind": "file", **source, "text": read_scene_text(p)}
