"""Training examples and batches: a scan and its ground truth, both in the network frame.

An example is made exactly the way inference sees a scan:

    scan (any frame) ──augment──▶ moved, thinned, noisier scan
         ──preprocess (the data layer's canonical frame, estimated on the augmented scan)──▶
         canonical cloud ──features.voxel_input──▶ VoxelInput
    ground truth ──the same rigid moves──▶ scene in the network frame ──codec──▶ target lines

so the network learns on frames estimated with the same errors it will meet at
inference. Augmentation happens *before* the frame is estimated: random yaw and
translation (which the frame must undo), point dropout, density changes and noise.

Sources of scenes:
- scene folders (`SceneFolder`: ours from `python -m model_runtime synth`, or the real ASE
  dataset), visited in a fresh shuffled order each pass;
- endless synthetic scenes generated on the fly, one seed per example, from the seed
  range TRAIN_SEEDS. Seeds from EVAL_SEED_START on are held out for evaluation: the
  benchmark and the model card generate their test scenes there.

Every example is a pure function of (run seed, example index): which scene, which
augmentation. Worker count, process count and resuming therefore never change the data.

numpy only down to `collate`, which builds the torch batch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..geometry import transform_scene, yaw_translation
from ..language import Scene
from . import codec
from .features import SHIFT, VoxelInput, voxel_input

if TYPE_CHECKING:  # the scene half of this module runs without torch (the dataset tools)
    import torch

EVAL_SEED_START = 1_000_000  # synthetic seeds >= this are reserved for evaluation, never trained on
TRAIN_SEEDS = (0, EVAL_SEED_START)  # [first, stop) of the seeds --synthetic draws from
MAX_TRIES = 5  # a scan whose frame cannot be estimated is replaced by another scene, this many times


# ---------------------------------------------------------------------------------
# Augmentation (before the canonical frame)


@dataclass
class Augment:
    """Random changes to a scan; each example draws its own amounts from these ranges."""

    yaw: bool = True  # any yaw in [-π, π)
    translation: float = 20.0  # m: ± this in x and y (and a tenth of it in z)
    dropout: float = 0.4  # up to this fraction of the points removed at random
    density_cells: float = 2.0  # m: cell size of the spatially varying thinning
    density_low: float = 0.25  # the thinnest a cell gets (fraction of its points kept)
    density_chance: float = 0.5  # how often an example gets the spatial thinning at all
    noise: float = 0.01  # m: up to this Gaussian noise added to every coordinate
    max_points: int = 250_000  # a larger scan is subsampled to this many points first

    @classmethod
    def off(cls) -> "Augment":
        return cls(yaw=False, translation=0.0, dropout=0.0, density_chance=0.0, noise=0.0)


def augment_scan(xyz: np.ndarray, rng: np.random.Generator, aug: Augment) -> tuple[np.ndarray, np.ndarray]:
    """→ (augmented points, the 4×4 rigid move applied to them; the scene must follow it)."""
    xyz = np.asarray(xyz, np.float64)
    if len(xyz) > aug.max_points:
        xyz = xyz[rng.choice(len(xyz), aug.max_points, replace=False)]
    keep = rng.random(len(xyz)) >= rng.uniform(0.0, aug.dropout)
    if rng.random() < aug.density_chance:  # some regions seen far less than others, as on a quick walk
        cells = np.floor(xyz[:, :2] / aug.density_cells).astype(np.int64)
        _, cell = np.unique(cells, axis=0, return_inverse=True)
        rate = rng.uniform(aug.density_low, 1.0, cell.max() + 1)
        keep &= rng.random(len(xyz)) < rate[cell.ravel()]
    if keep.sum() >= 100:  # never thin a tiny scan into nothing
        xyz = xyz[keep]
    if aug.noise > 0:
        xyz = xyz + rng.normal(0.0, rng.uniform(0.0, aug.noise), xyz.shape)
    yaw = rng.uniform(-math.pi, math.pi) if aug.yaw else 0.0
    t = aug.translation
    move = yaw_translation(yaw, rng.uniform(-t, t, 3) * (1.0, 1.0, 0.1))
    return xyz @ move[:3, :3].T + move[:3, 3], move


# ---------------------------------------------------------------------------------
# One example


@dataclass
class Example:
    name: str
    voxels: VoxelInput
    targets: dict[str, np.ndarray]  # codec.encode_targets of START, entities…, STOP (≤ max_len + 1 lines)
    to_network: np.ndarray = field(default_factory=lambda: np.eye(4))  # scan → network frame (z-rotation + shift)


def upright_part(matrix: np.ndarray) -> np.ndarray:
    """The z-rotation + translation nearest to a canonical-frame transform.

    The data layer's frame may also level a small floor tilt (≤ 5°). Training scans are
    z-up by construction, so a tilt it finds there is an estimation error; scene
    entities cannot be tilted (walls stand upright), so cloud and scene both take
    this upright part, which keeps them exactly aligned."""
    m = np.asarray(matrix, np.float64)
    if m[2, 2] < math.cos(math.radians(5.0)):
        raise ValueError("the estimated frame turns the scan on its side (is it z-up?)")
    return yaw_translation(math.atan2(m[1, 0], m[0, 0]), m[:3, 3])


def make_example(name: str, scene: Scene, xyz: np.ndarray, rng: np.random.Generator, *,
                 augment: Augment | None, voxel_size: float, max_len: int) -> Example:
    """Scan + ground truth (same frame, z up) → an Example in the network frame."""
    from ..pointcloud import preprocess

    move = np.eye(4)
    if augment is not None:
        xyz, move = augment_scan(xyz, rng, augment)
    prepared = preprocess(xyz, voxel_size=voxel_size, up="z")  # as at inference, on the augmented scan
    to_canonical = upright_part(prepared.to_canonical)
    if np.allclose(to_canonical, prepared.to_canonical, atol=1e-9):
        canonical = prepared.cloud.xyz
    else:
        canonical = (np.asarray(xyz, np.float64) @ to_canonical[:3, :3].T + to_canonical[:3, 3]).astype(np.float32)
    to_network = yaw_translation(0.0, SHIFT) @ to_canonical @ move
    lines = codec.scene_to_lines(transform_scene(scene, to_network))
    targets = codec.encode_targets(lines, max_len + 1)  # inputs are lines[:-1], so ≤ max_len steps
    return Example(name, voxel_input(canonical, voxel_size), targets, to_network)


# ---------------------------------------------------------------------------------
# Sources of scenes and the dataset over them


class FolderScenes:
    """The scenes of one or more dataset folders, as one list."""

    def __init__(self, roots):
        from ..dataset import SceneFolder

        self.folders = [SceneFolder(root) for root in roots]
        self.index = [(f, name) for f in self.folders for name in f.names]
        if not self.index:
            raise ValueError(f"no scenes (folders with ase_scene_language.txt and semidense_points.csv.gz) "
                             f"under {', '.join(str(r) for r in roots)}")

    def __len__(self) -> int:
        return len(self.index)

    def scene(self, index: int, run_seed: int) -> tuple[str, Scene, np.ndarray]:
        n = len(self.index)
        order = np.random.default_rng([run_seed, index // n, 7]).permutation(n)  # a new order each pass
        folder, name = self.index[order[index % n]]
        sample = folder.load(name)
        return f"{folder.root.name}/{name}", sample.scene, sample.cloud.xyz


class SyntheticScenes:
    """Endless generated scenes: example i gets seed first + i // reuse (wrapping inside
    [first, stop)). With reuse > 1 a generated scene serves that many consecutive examples,
    each with its own augmentation: generating a scan costs more than the training step
    on it, so on a CPU reuse 2 nearly doubles the examples per second."""

    def __init__(self, first: int = TRAIN_SEEDS[0], stop: int = TRAIN_SEEDS[1], hard_fraction: float = 0.5,
                 reuse: int = 1):
        if reuse < 1:
            raise ValueError(f"scene reuse must be at least 1, got {reuse}")
        if not 0 <= first < stop:
            raise ValueError(f"synthetic seed range must satisfy 0 <= first < stop, got {first}:{stop}")
        if stop > EVAL_SEED_START:
            raise ValueError(f"synthetic training seeds must stay below {EVAL_SEED_START:,} "
                             f"(those are held out for evaluation), got stop {stop}")
        self.first, self.stop, self.hard_fraction, self.reuse = first, stop, hard_fraction, reuse
        self._last = None  # (seed, scene, points): the scene the previous example of this process used

    def __len__(self) -> int:
        return self.stop - self.first

    def scene(self, index: int, run_seed: int) -> tuple[str, Scene, np.ndarray]:
        from ..synth import generate_scene

        seed = self.first + (index // self.reuse + run_seed * 7919) % (self.stop - self.first)
        if self._last is None or self._last[0] != seed:
            hard = np.random.default_rng([seed, 11]).random() < self.hard_fraction
            synth = generate_scene(seed, difficulty="hard" if hard else "normal")
            self._last = (seed, synth.scene, synth.xyz[synth.good])  # the dataset's default thresholds
        return f"synth/{seed}", self._last[1], self._last[2]


class MixedScenes:
    """Alternate between sources: example i comes from source i mod len(sources)."""

    def __init__(self, sources: list):
        self.sources = sources

    def scene(self, index: int, run_seed: int):
        k = len(self.sources)
        return self.sources[index % k].scene(index // k, run_seed)


class Examples:
    """Map-style dataset: index → Example, a pure function of (run seed, index)."""

    def __init__(self, source, *, run_seed: int, voxel_size: float, max_len: int, augment: Augment | None = Augment()):
        self.source, self.run_seed = source, run_seed
        self.voxel_size, self.max_len, self.augment = voxel_size, max_len, augment

    def __getitem__(self, index: int) -> Example:
        error = None
        for attempt in range(MAX_TRIES):  # a scan the frame cannot handle is replaced, not fatal
            i = index + attempt * 1_000_003
            rng = np.random.default_rng([self.run_seed, i, 3])
            try:
                name, scene, xyz = self.source.scene(i, self.run_seed)
                return make_example(name, scene, xyz, rng, augment=self.augment,
                                    voxel_size=self.voxel_size, max_len=self.max_len)
            except ValueError as exc:  # SceneError, CloudReadError and frame errors are all ValueErrors
                error = exc
        raise ValueError(f"example {index}: {MAX_TRIES} scenes in a row could not be used; last: {error}")


class StepSampler:
    """The example indices one process reads, step after step: step s, rank r, slot j →
    (s · world + r) · batch + j. Ranks never share an example; resuming at a step
    continues the very same stream."""

    def __init__(self, first_step: int, last_step: int, batch_size: int, rank: int = 0, world: int = 1):
        self.first_step, self.last_step = first_step, last_step
        self.batch_size, self.rank, self.world = batch_size, rank, world

    def __iter__(self):
        for step in range(self.first_step, self.last_step):
            base = (step * self.world + self.rank) * self.batch_size
            yield from range(base, base + self.batch_size)

    def __len__(self) -> int:
        return (self.last_step - self.first_step) * self.batch_size


# ---------------------------------------------------------------------------------
# Batches (torch)


@dataclass
class Batch:
    coords: "torch.Tensor"  # (N, 4) int64: batch, x, y, z voxel indices
    feats: "torch.Tensor"  # (N, 5) float32
    batch_size: int
    commands: "torch.Tensor"  # (B, T) input lines: START, entities…
    values: "torch.Tensor"  # (B, T, P) their normalised parameter values
    targets: dict  # the next lines: commands (B, T), bins (B, T, P), fracs (B, T, P), valid (B, T)
    names: list

    def to(self, device) -> "Batch":
        move = lambda t: t.to(device, non_blocking=True)  # noqa: E731
        return Batch(move(self.coords), move(self.feats), self.batch_size, move(self.commands), move(self.values),
                     {k: move(v) for k, v in self.targets.items()}, self.names)


def collate(examples: list[Example]) -> Batch:
    """Voxels stacked with a batch column; lines padded to the longest (input t → target t + 1)."""
    import torch

    B = len(examples)
    T = max(len(e.targets["commands"]) for e in examples) - 1
    P = codec.MAX_PARAMS
    commands = np.full((B, T), codec.STOP, np.int64)
    values = np.zeros((B, T, P), np.float32)
    t_commands = np.full((B, T), codec.STOP, np.int64)
    t_bins = np.zeros((B, T, P), np.int64)
    t_fracs = np.zeros((B, T, P), np.float32)
    valid = np.zeros((B, T), bool)
    for b, e in enumerate(examples):
        n = len(e.targets["commands"]) - 1
        commands[b, :n] = e.targets["commands"][:-1]
        values[b, :n] = e.targets["values"][:-1]
        t_commands[b, :n] = e.targets["commands"][1:]
        t_bins[b, :n] = e.targets["bins"][1:]
        t_fracs[b, :n] = e.targets["fracs"][1:]
        valid[b, :n] = True
    coords = np.concatenate([np.c_[np.full(len(e.voxels.coords), b, np.int64), e.voxels.coords]
                             for b, e in enumerate(examples)])
    feats = np.concatenate([e.voxels.feats for e in examples])
    t = torch.from_numpy
    return Batch(t(coords), t(feats), B, t(commands), t(values),
                 {"commands": t(t_commands), "bins": t(t_bins), "fracs": t(t_fracs), "valid": t(valid)},
                 [e.name for e in examples])
