"""The scenes shipped with the package (``cbf_ompl/geometry/scenes/*.toml``), found by name."""

from __future__ import annotations

import importlib.resources
import os
from pathlib import Path
from typing import Any

from ..exceptions import SceneError
from .scene import Scene

__all__ = [
    "builtin_scene_names",
    "builtin_scene_path",
    "load_scene",
]


def _scenes_dir() -> Any:
    return importlib.resources.files("cbf_ompl.geometry").joinpath("scenes")


def builtin_scene_names() -> list[str]:
    """Names of the scenes shipped with the package, sorted."""
    suffix = ".toml"
    names = (entry.name for entry in _scenes_dir().iterdir())
    return sorted(n[: -len(suffix)] for n in names if n.endswith(suffix))


def builtin_scene_path(name: str) -> Path:
    """Path of the built-in scene file ``name``.

    Raises
    ------
    SceneError
        On field ``"scene"`` if there is no such built-in scene.
    """
    names = builtin_scene_names()
    if name not in names:
        raise SceneError("scene", name, f"no such built-in scene; built-in scenes are {names}")
    return Path(str(_scenes_dir().joinpath(f"{name}.toml")))


def load_scene(name_or_path: str | os.PathLike[str]) -> Scene:
    """Load a built-in scene by name, or a scene file by path.

    A built-in name wins over a file of the same name in the working
    directory.

    Raises
    ------
    SceneError
        On field ``"scene"`` if the argument is not a str or path, or is
        neither a built-in name nor an existing path; on field ``"path"``
        for a path that is no regular file (a directory, a FIFO);
        otherwise as :meth:`Scene.from_file`.
    """
    if not isinstance(name_or_path, (str, os.PathLike)):
        kind = type(name_or_path).__name__
        raise SceneError("scene", name_or_path, f"expected a built-in scene name or a file path, got {kind}")
    if isinstance(name_or_path, str) and name_or_path in builtin_scene_names():
        return Scene.from_file(builtin_scene_path(name_or_path))
    p = Path(name_or_path)
    if p.exists() or p.is_symlink():
        # A directory or FIFO is named as what it is (read_scene_file refuses it).
        return Scene.from_file(p)
    raise SceneError(
        "scene",
        str(name_or_path),
        f"neither a built-in scene nor an existing file; built-in scenes are {builtin_scene_names()}",
    )
