"""A folder of scenes in the Aria Synthetic Environments layout, read without torch.

    root/<scene>/ase_scene_language.txt    the ground truth (scene language)
    root/<scene>/semidense_points.csv.gz   the semi-dense points

Works the same on our generated scenes and on the real dataset. Scene folders come in
natural order (2 before 10); folders missing either file are not scenes and are
skipped. A scene that cannot be read raises a one-line error naming it, or with
`skip_bad=True` is left out and listed in `SceneFolder.skipped`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from .language import Scene, ScriptError, parse
from .pointcloud import CloudReadError, PointCloud, read_cloud

SCRIPT_NAME = "ase_scene_language.txt"
POINTS_NAME = "semidense_points.csv.gz"


@dataclass
class SceneSample:
    name: str
    cloud: PointCloud
    scene: Scene

    def __iter__(self):  # name, cloud, scene = sample
        return iter((self.name, self.cloud, self.scene))


class SceneError(ValueError):
    """One scene folder that cannot be used; the message names it and the reason."""


def _natural_key(name: str):
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


class SceneFolder:
    """The scenes under `root`, indexable (len, [i]) and iterable, like a torch Dataset."""

    def __init__(self, root, *, check: bool = True, skip_bad: bool = False, **cloud_options):
        self.root = Path(root)
        if not self.root.is_dir():
            raise SceneError(f"{self.root}: no such folder of scenes")
        self.check, self.skip_bad, self.cloud_options = check, skip_bad, cloud_options
        self.names = sorted((p.name for p in self.root.iterdir()
                             if (p / SCRIPT_NAME).is_file() and (p / POINTS_NAME).is_file()), key=_natural_key)
        self.skipped: list[str] = []  # "name: reason" of the scenes left out while iterating

    def __len__(self) -> int:
        return len(self.names)

    def __getitem__(self, index: int) -> SceneSample:
        return self.load(self.names[index])

    def load(self, name: str) -> SceneSample:
        folder = self.root / name
        try:
            text = (folder / SCRIPT_NAME).read_text(encoding="utf-8")
            scene = parse(text, check=self.check)
        except (OSError, UnicodeError) as exc:
            raise SceneError(f"{folder / SCRIPT_NAME}: cannot read it ({exc})") from None
        except ScriptError as exc:
            raise SceneError(f"{folder / SCRIPT_NAME}: {exc}") from None
        try:
            cloud = read_cloud(folder / POINTS_NAME, **self.cloud_options)
        except CloudReadError as exc:
            raise SceneError(str(exc)) from None
        return SceneSample(name=name, cloud=cloud, scene=scene)

    def __iter__(self) -> Iterator[SceneSample]:
        for name in self.names:
            try:
                yield self.load(name)
            except SceneError as exc:
                if not self.skip_bad:
                    raise
                self.skipped.append(str(exc))


def iter_scenes(root, **options) -> Iterator[SceneSample]:
    """(name, cloud, scene) for every scene under `root`; options as for SceneFolder
    (check=, skip_bad=, and the cloud reader's max_inv_dist_std= / max_dist_std=)."""
    return iter(SceneFolder(root, **options))
