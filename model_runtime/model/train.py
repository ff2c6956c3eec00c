"""`python -m model_runtime train`: train the network, and export a checkpoint for the runtime.

    python -m model_runtime train --synthetic --out runs/small                # endless generated scenes
    python -m model_runtime train --data scenes/ ase/ --out runs/a --config thesis --device cuda
    python -m model_runtime train --synthetic --out runs/small --resume --epochs 20   # go on
    torchrun --nproc_per_node 4 -m model_runtime train --data ase/ --out runs/big    # several processes
    python -m model_runtime train --export runs/small/last.pt model_runtime/weights/scenescript_small.npz

The recipe (learning rate, schedule, batch, epochs…) comes from the config JSON's "train"
part (configs/small.json by default) and flags override it. The default schedule is a
linear warm-up then a cosine decay to `min_lr_ratio`·lr; `schedule: "step"` is the
thesis's (halve every `step_epochs` epochs). AdamW; gradient clipping; on CUDA, mixed
precision (bf16 where the card has it, else fp16 with a gradient scaler).

An epoch is `steps_per_epoch` steps (the synthetic source is endless). After each, the
run folder gets last.pt (model, optimizer, scaler, epoch, step, config, RNG states),
loss.csv (a row per step) and loss.png. Example k of a run is a pure function of
(--seed, k), so a resumed run, or one with more processes, reads the same data stream.

Several processes: under torchrun (RANK / WORLD_SIZE / LOCAL_RANK in the environment) it
runs DistributedDataParallel, gloo on CPU and nccl on GPU; each process reads its own
examples, and only rank 0 writes.
"""

from __future__ import annotations

import json
import math
import os
import random
import sys
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch
from torch import nn

from . import curves, data
from .network import ModelConfig, SceneScriptModel, count_parameters, state_to_numpy
from .sparse import SparseTensor

CONFIG_DIR = Path(__file__).with_name("configs")
CHECKPOINT = "last.pt"
MAX_EXPORT_BYTES = 30 * 1024 * 1024  # the shipped weights must fit in the package


@dataclass
class Recipe:
    """How to train (the config's "train" part)."""

    lr: float = 3e-4
    weight_decay: float = 0.01
    schedule: str = "cosine"  # "cosine" (warm-up + cosine), "step" (the thesis: × step_factor every step_epochs), "constant"
    warmup_steps: int = 100
    min_lr_ratio: float = 0.05
    step_epochs: int = 10
    step_factor: float = 0.5
    clip: float = 1.0
    batch_size: int = 4
    epochs: int = 10
    steps_per_epoch: int = 50
    hard_fraction: float = 0.5  # share of synthetic scenes generated at the "hard" difficulty
    scene_reuse: int = 1  # examples (each augmented afresh) per generated synthetic scene

    def __post_init__(self):
        if self.schedule not in ("cosine", "step", "constant"):
            raise ValueError(f"schedule must be cosine, step or constant, got {self.schedule!r}")
        for name in ("batch_size", "epochs", "steps_per_epoch", "step_epochs", "scene_reuse"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        if not self.lr > 0:
            raise ValueError(f"lr must be positive, got {self.lr}")

    def lr_at(self, step: int) -> float:
        """The learning rate of optimizer step `step` (0-based)."""
        warm = min(1.0, (step + 1) / self.warmup_steps) if self.warmup_steps > 0 else 1.0
        if self.schedule == "constant":
            return self.lr * warm
        if self.schedule == "step":
            return self.lr * warm * self.step_factor ** (step // self.steps_per_epoch // self.step_epochs)
        total = self.epochs * self.steps_per_epoch
        progress = min(1.0, max(0.0, (step - self.warmup_steps) / max(1, total - 1 - self.warmup_steps)))
        floor = self.min_lr_ratio
        return self.lr * warm * (floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * progress)))


def load_config(name_or_path: str) -> tuple[ModelConfig, Recipe]:
    """'small', 'thesis' (configs/<name>.json) or a path to a JSON with "model" and "train"."""
    path = CONFIG_DIR / f"{name_or_path}.json"
    if not path.is_file():
        path = Path(name_or_path)
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in CONFIG_DIR.glob("*.json")))
        raise ValueError(f"config {name_or_path!r}: neither a known name ({known}) nor a JSON file")
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(raw, dict) or not isinstance(raw.get("model", {}), dict) or not isinstance(raw.get("train", {}), dict):
        raise ValueError(f"{path}: expected an object with 'model' and 'train' objects")
    return (_build(ModelConfig, raw.get("model", {}), path, "model"),
            _build(Recipe, raw.get("train", {}), path, "train"))


def _build(cls, values: dict, path, part: str):
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"{path}: unknown '{part}' keys {', '.join(unknown)} (known: {', '.join(sorted(known))})")
    try:
        return cls(**values)
    except TypeError as exc:
        raise ValueError(f"{path}: bad '{part}' values ({exc})") from None


# ---------------------------------------------------------------------------------
# Command line


def add_arguments(parser) -> None:
    src = parser.add_argument_group("data")
    src.add_argument("--data", nargs="+", metavar="DIR", help="folders of scenes (<scene>/ase_scene_language.txt + "
                     "semidense_points.csv.gz): ours or the real dataset")
    src.add_argument("--synthetic", action="store_true", help="generate scenes on the fly (endless); with --data, "
                     "alternate between both")
    src.add_argument("--synthetic-seeds", default=f"{data.TRAIN_SEEDS[0]}:{data.TRAIN_SEEDS[1]}", metavar="A:B",
                     help=f"seed range of generated scenes (default %(default)s; seeds >= {data.EVAL_SEED_START:,} "
                     "are held out for evaluation)")
    src.add_argument("--no-augment", action="store_true", help="use the scans as they are (no yaw, thinning, noise)")
    run = parser.add_argument_group("run")
    run.add_argument("--out", help="run folder: last.pt, config.json, loss.csv, loss.png")
    run.add_argument("--config", default="small", help="small, thesis, or a JSON path (default small)")
    run.add_argument("--epochs", type=int, help="total epochs (overrides the config)")
    run.add_argument("--steps-per-epoch", type=int, help="optimizer steps per epoch (overrides the config)")
    run.add_argument("--batch-size", type=int, help="scenes per step and process (overrides the config)")
    run.add_argument("--lr", type=float, help="peak learning rate (overrides the config)")
    run.add_argument("--schedule", choices=("cosine", "step", "constant"), help="learning-rate schedule")
    run.add_argument("--resume", action="store_true", help="continue the run in --out from its last.pt")
    run.add_argument("--seed", type=int, default=0, help="seed of weights, data order and augmentation (default 0)")
    run.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto", help="default: cuda if available")
    run.add_argument("--workers", type=int, default=1, help="data-loading processes per training process "
                     "(default 1; 0 = in the training process)")
    run.add_argument("--threads", type=int, help="torch CPU threads per process (default: cores / processes - workers)")
    parser.add_argument("--export", nargs=2, metavar=("CHECKPOINT", "OUT_NPZ"),
                        help="instead of training: write a checkpoint's weights + config for the numpy runtime")
    parser.add_argument("--export-dtype", choices=("float16", "float32"), default="float16",
                        help="precision of exported weights (default float16: half the size)")


def run(args) -> int:
    if args.export:
        path = export(args.export[0], args.export[1], dtype=args.export_dtype)
        print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)")
        return 0
    if not args.out:
        raise ValueError("--out is required (the run folder)")
    if not args.data and not args.synthetic:
        raise ValueError("give --data DIR… and/or --synthetic")
    model_cfg, recipe = load_config(args.config)
    overrides = {"epochs": args.epochs, "steps_per_epoch": args.steps_per_epoch, "batch_size": args.batch_size,
                 "lr": args.lr, "schedule": args.schedule}
    recipe = Recipe(**{**asdict(recipe), **{k: v for k, v in overrides.items() if v is not None}})
    train(model_cfg, recipe, out=args.out, data_dirs=args.data, synthetic=args.synthetic,
          synthetic_seeds=_seed_range(args.synthetic_seeds), augment=not args.no_augment, resume=args.resume,
          seed=args.seed, device=args.device, workers=args.workers, threads=args.threads)
    return 0


def _seed_range(text: str) -> tuple[int, int]:
    try:
        first, stop = (int(x) for x in text.split(":"))
    except ValueError:
        raise ValueError(f"--synthetic-seeds must be A:B (two integers), got {text!r}") from None
    return first, stop


# ---------------------------------------------------------------------------------
# Processes and devices


@dataclass
class Dist:
    rank: int = 0
    world: int = 1
    local_rank: int = 0
    local_world: int = 1

    @property
    def main(self) -> bool:
        return self.rank == 0


def _start_processes(device: str) -> Dist:
    """Join torchrun's process group when its variables are set; otherwise one process."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return Dist()
    import torch.distributed as tdist

    if not tdist.is_initialized():
        tdist.init_process_group("nccl" if device.startswith("cuda") else "gloo")
    return Dist(int(os.environ["RANK"]), world, int(os.environ.get("LOCAL_RANK", "0")),
                int(os.environ.get("LOCAL_WORLD_SIZE", str(world))))


def _pick_device(choice: str, dist: Dist) -> torch.device:
    if choice == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: no CUDA device is available to torch")
    if choice == "cuda" or (choice == "auto" and torch.cuda.is_available()):
        torch.cuda.set_device(dist.local_rank)
        return torch.device("cuda", dist.local_rank)
    return torch.device("cpu")


class TrainStep(nn.Module):
    """Forward and loss in one module, so DistributedDataParallel sees the heads the loss
    uses (they run outside the model's forward)."""

    def __init__(self, model: SceneScriptModel):
        super().__init__()
        self.model = model

    def forward(self, coords, feats, batch_size: int, commands, values, targets):
        hidden = self.model(SparseTensor(coords, feats), batch_size, commands, values)
        return self.model.loss(hidden.float(), targets)


def _autocast(device: torch.device):
    """bf16 autocast on CUDA cards that have it, fp16 (with a scaler) on older ones; none on CPU."""
    if device.type != "cuda":
        return None, None
    dtype = torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16
    return dtype, torch.amp.GradScaler("cuda", enabled=dtype == torch.float16)


# ---------------------------------------------------------------------------------
# Training


def make_source(data_dirs, synthetic: bool, synthetic_seeds=data.TRAIN_SEEDS, hard_fraction: float = 0.5,
                reuse: int = 1):
    sources = []
    if data_dirs:
        sources.append(data.FolderScenes(data_dirs))
    if synthetic:
        sources.append(data.SyntheticScenes(*synthetic_seeds, hard_fraction=hard_fraction, reuse=reuse))
    return sources[0] if len(sources) == 1 else data.MixedScenes(sources)


def _worker_init(_):
    torch.set_num_threads(1)  # workers run numpy; torch threads would only fight the training process


def train(model_cfg: ModelConfig, recipe: Recipe, *, out, data_dirs=None, synthetic: bool = False,
          synthetic_seeds=data.TRAIN_SEEDS, augment: bool = True, resume: bool = False, seed: int = 0,
          device: str = "auto", workers: int = 1, threads: int | None = None, log=sys.stderr) -> dict:
    """Train into the run folder `out`; → a summary (epochs, steps, seconds, last loss, and
    the trained `model` of this process)."""
    out = Path(out)
    dist = _start_processes("cuda" if device == "cuda" or (device == "auto" and torch.cuda.is_available()) else "cpu")
    dev = _pick_device(device, dist)
    if dev.type == "cpu":
        # Leave the data workers their cores: oversubscribed torch threads spin-wait, and
        # a step measured 10x slower with 2 threads than with 1 on a busy 2-core machine.
        torch.set_num_threads(threads or max(1, (os.cpu_count() or 1) // dist.local_world - workers))
    checkpoint_path = out / CHECKPOINT
    state = None
    if resume:
        if not checkpoint_path.is_file():
            raise ValueError(f"--resume: no {checkpoint_path} to resume from")
        state = torch.load(checkpoint_path, map_location="cpu", weights_only=False)  # our own file: RNG states inside
        model_cfg = ModelConfig(**state["model_config"])
    elif checkpoint_path.exists():
        raise ValueError(f"{checkpoint_path} exists: pass --resume to continue that run, or another --out")
    source = make_source(data_dirs, synthetic, synthetic_seeds, recipe.hard_fraction, recipe.scene_reuse)

    _seed_everything(seed + dist.rank)
    model = SceneScriptModel(model_cfg).to(dev)
    optimizer = torch.optim.AdamW(model.parameters(), lr=recipe.lr, weight_decay=recipe.weight_decay)
    amp_dtype, scaler = _autocast(dev)
    first_epoch, elapsed = 0, 0.0
    if state is not None:
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        if scaler is not None and state.get("scaler"):
            scaler.load_state_dict(state["scaler"])
        first_epoch, elapsed = state["epoch"], state.get("seconds", 0.0)
        _restore_rng(state["rng"], dist.rank)
    step_module = TrainStep(model)
    if dist.world > 1:
        step_module = nn.parallel.DistributedDataParallel(
            step_module, device_ids=[dev.index] if dev.type == "cuda" else None,
            find_unused_parameters=True)  # a batch without windows leaves the window heads unused
    if dist.main:
        out.mkdir(parents=True, exist_ok=True)
        (out / "config.json").write_text(json.dumps({"model": model_cfg.to_dict(), "train": asdict(recipe),
                                                     "data": {"dirs": [str(d) for d in data_dirs or []],
                                                              "synthetic": synthetic,
                                                              "synthetic_seeds": list(synthetic_seeds),
                                                              "augment": augment},
                                                     "seed": seed, "processes": dist.world}, indent=1) + "\n")
        curves.truncate_after(out / "loss.csv", first_epoch * recipe.steps_per_epoch - 1)
        if state is None:
            print(f"training {count_parameters(model):,} parameters on {dev} × {dist.world} process(es); "
                  f"batch {recipe.batch_size} per process", file=log)

    examples = data.Examples(source, run_seed=seed, voxel_size=model_cfg.voxel_size, max_len=model_cfg.max_len,
                             augment=data.Augment() if augment else None)
    summary = {"epochs": first_epoch, "steps": first_epoch * recipe.steps_per_epoch, "seconds": elapsed}
    total_steps = recipe.epochs * recipe.steps_per_epoch
    progress = Progress(total_steps, first_epoch * recipe.steps_per_epoch, recipe.batch_size * dist.world, log,
                        enabled=dist.main)
    for epoch in range(first_epoch, recipe.epochs):
        first = epoch * recipe.steps_per_epoch
        loader = torch.utils.data.DataLoader(
            examples, batch_size=recipe.batch_size, collate_fn=data.collate, num_workers=workers,
            sampler=data.StepSampler(first, first + recipe.steps_per_epoch, recipe.batch_size, dist.rank, dist.world),
            worker_init_fn=_worker_init, prefetch_factor=2 if workers else None)
        model.train()
        rows, started = [], time.perf_counter()
        for i, batch in enumerate(loader):
            step = first + i
            row = _one_step(step_module, optimizer, scaler, amp_dtype, batch.to(dev), recipe, step, dist)
            row.update(epoch=epoch, step=step, seconds=elapsed + time.perf_counter() - started)
            rows.append(row)
            progress.update(step + 1, epoch, row)
            if dist.main and len(rows) % 10 == 0:  # the CSV grows while the run goes, for a look mid-epoch
                curves.append_rows(out / "loss.csv", rows[-10:])
        elapsed += time.perf_counter() - started
        summary = {"epochs": epoch + 1, "steps": first + recipe.steps_per_epoch, "seconds": elapsed,
                   "loss": rows[-1]["loss"] if rows else float("nan")}
        if dist.main:
            curves.append_rows(out / "loss.csv", rows[len(rows) - len(rows) % 10:])
            curves.plot(out / "loss.csv", out / "loss.png")
            _save_checkpoint(checkpoint_path, model, optimizer, scaler, model_cfg, recipe, epoch + 1,
                             first + recipe.steps_per_epoch, elapsed, seed)
            progress.epoch_done(epoch, recipe.epochs, rows)
    if dist.world > 1:
        import torch.distributed as tdist

        tdist.barrier()  # rank 0 has written the checkpoint before anyone leaves
        tdist.destroy_process_group()
    return {**summary, "model": model}


def _one_step(step_module, optimizer, scaler, amp_dtype, batch, recipe: Recipe, step: int, dist: Dist) -> dict:
    lr = recipe.lr_at(step)
    for group in optimizer.param_groups:
        group["lr"] = lr
    optimizer.zero_grad(set_to_none=True)
    device_type = batch.coords.device.type
    with torch.autocast(device_type, dtype=amp_dtype or torch.bfloat16, enabled=amp_dtype is not None):
        loss, parts = step_module(batch.coords, batch.feats, batch.batch_size, batch.commands, batch.values,
                                  batch.targets)
    if not torch.isfinite(loss):
        raise ValueError(f"step {step}: the loss is {float(loss)}; training diverged (try a lower --lr)")
    if scaler is not None:
        scaler.scale(loss).backward()
        scaler.unscale_(optimizer)
    else:
        loss.backward()
    grad_norm = nn.utils.clip_grad_norm_(optimizer.param_groups[0]["params"], recipe.clip)
    if scaler is not None:
        scaler.step(optimizer)
        scaler.update()
    else:
        optimizer.step()
    numbers = torch.tensor([loss.item(), parts["command"], parts["bins"], parts["fracs"]], dtype=torch.float64)
    if dist.world > 1:  # log the mean over processes (the gradients already are)
        import torch.distributed as tdist

        numbers = numbers.to(batch.coords.device)
        tdist.all_reduce(numbers)
        numbers = numbers.cpu() / dist.world
    loss_v, command, bins, fracs = numbers.tolist()
    return {"lr": lr, "loss": loss_v, "command": command, "bins": bins, "fracs": fracs, "grad_norm": float(grad_norm)}


# ---------------------------------------------------------------------------------
# Seeds, checkpoints, progress


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def _rng_state() -> dict:
    state = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _restore_rng(state: dict, rank: int) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    if rank:  # rank 0's states were saved; the others need their own dropout streams
        torch.manual_seed(int(torch.randint(0, 2**31, ())) + rank)


def _save_checkpoint(path: Path, model, optimizer, scaler, model_cfg, recipe, epoch, step, seconds, seed) -> None:
    state = {"model": model.state_dict(), "optimizer": optimizer.state_dict(),
             "scaler": scaler.state_dict() if scaler is not None else None,
             "model_config": model_cfg.to_dict(), "recipe": asdict(recipe), "epoch": epoch, "step": step,
             "seconds": seconds, "seed": seed, "rng": _rng_state(), "torch": torch.__version__}
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)  # a run killed mid-save keeps its previous checkpoint


def _clock(seconds: float) -> str:
    seconds = int(max(seconds, 0))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


class Progress:
    """One status line on stderr: a bar, steps, seconds per step, scenes per hour, ETA, losses.
    On a terminal it redraws in place; in a log file it prints a line every ~5% or minute."""

    def __init__(self, total: int, done: int, scenes_per_step: int, stream, enabled: bool = True):
        self.total, self.start_done, self.scenes = total, done, scenes_per_step
        self.stream, self.enabled = stream, enabled
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.t0 = self.last_print = time.perf_counter()
        self.every = max(1, total // 20)

    def update(self, done: int, epoch: int, row: dict) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        rate = (now - self.t0) / max(done - self.start_done, 1)  # s per step
        width = 24
        filled = int(width * done / self.total)
        line = (f"epoch {epoch + 1} [{'#' * filled}{'.' * (width - filled)}] {done}/{self.total} "
                f"{rate:.2f} s/step {3600 / rate * self.scenes:.0f} scenes/h ETA {_clock(rate * (self.total - done))} "
                f"loss {row['loss']:.3f} (cmd {row['command']:.3f} bins {row['bins']:.3f} frac {row['fracs']:.3f}) "
                f"lr {row['lr']:.2e}")
        if self.tty:
            print("\r" + line, end="", file=self.stream, flush=True)
        elif done % self.every == 0 or now - self.last_print > 60 or done == self.total:
            print(line, file=self.stream, flush=True)
            self.last_print = now

    def epoch_done(self, epoch: int, epochs: int, rows: list[dict]) -> None:
        if self.tty:
            print(file=self.stream)
        mean = np.mean([r["loss"] for r in rows]) if rows else float("nan")
        print(f"epoch {epoch + 1}/{epochs} done: mean loss {mean:.4f}; checkpoint written", file=self.stream, flush=True)


# ---------------------------------------------------------------------------------
# Export for the numpy runtime


def export(checkpoint, out, *, dtype: str = "float16") -> Path:
    """A checkpoint → one .npz of state_dict arrays with the model config inside (key
    `config.json`, the runtime's format) and the same config beside it as <name>.json."""
    checkpoint, out = Path(checkpoint), Path(out)
    if not checkpoint.is_file():
        raise ValueError(f"{checkpoint}: no such checkpoint")
    try:
        state = torch.load(checkpoint, map_location="cpu", weights_only=False)
        model = SceneScriptModel(ModelConfig(**state["model_config"]))
        model.load_state_dict(state["model"])
    except (KeyError, RuntimeError, TypeError, EOFError) as exc:
        raise ValueError(f"{checkpoint}: not a training checkpoint of this model ({type(exc).__name__}: {exc})") from None
    arrays = {k: v.astype(dtype) for k, v in state_to_numpy(model).items()}
    config = {**model.cfg.to_dict(), "dtype": dtype, "parameters": count_parameters(model),
              "training": {"epoch": state["epoch"], "step": state["step"], "seconds": round(state["seconds"], 1),
                           "seed": state["seed"], "recipe": state["recipe"], "torch": state.get("torch")}}
    from ..runtime.weights import CONFIG_KEY

    arrays[CONFIG_KEY] = np.array(json.dumps(config))
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "wb") as f:  # an open file: np.savez would otherwise append ".npz" to other names
        np.savez_compressed(f, **arrays)
    out.with_suffix(".json").write_text(json.dumps(config, indent=1) + "\n")
    if out.stat().st_size > MAX_EXPORT_BYTES:
        print(f"warning: {out} is {out.stat().st_size / 1e6:.1f} MB, more than the package's "
              f"{MAX_EXPORT_BYTES / 2**20:.0f} MiB", file=sys.stderr)
    return out
