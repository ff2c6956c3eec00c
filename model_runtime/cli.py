"""`python -m model_runtime <command> …`: one sub-command per area of the runtime.

Each area keeps its own command in its own module, with `add_arguments(parser)` and
`run(args) -> int`; this file only lists them, so adding one is one line here.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# name → (module that implements it, one-line help)
COMMANDS = {
    "synth": ("model_runtime.synth.cli", "generate training scenes and their simulated scans"),
    "evaluate": ("model_runtime.metrics.cli", "score predicted scripts against ground truth"),
    "train": ("model_runtime.model.train", "train the network on scene folders or endless synthetic scenes"),
    "predict": ("model_runtime.predict", "reconstruct scene scripts from scans"),
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = argparse.ArgumentParser(prog="python -m model_runtime", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    parsers = {name: sub.add_parser(name, help=help_text) for name, (_, help_text) in COMMANDS.items()}
    # Import only the chosen command's module: `synth` should not pay for torch.
    name = next((a for a in argv if not a.startswith("-")), None)
    module = None
    if name in COMMANDS:
        try:
            module = importlib.import_module(COMMANDS[name][0])
        except ImportError as exc:  # an area whose optional dependency is missing
            print(f"error: '{name}' is unavailable: {exc}", file=sys.stderr)
            return 2
        module.add_arguments(parsers[name])
    args = parser.parse_args(argv)
    try:
        return int(module.run(args) or 0)
    except (OSError, ValueError) as exc:  # a user's bad file or value: one line, no traceback
        print(f"error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
