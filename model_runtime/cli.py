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
    "bench": ("model_runtime.bench", "print the runtime's speed and accuracy figures"),
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m model_runtime", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    modules = {}
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text)
        try:
            modules[name] = importlib.import_module(module_name)
        except ImportError as exc:  # an area whose optional dependency is missing
            modules[name] = exc
            continue
        modules[name].add_arguments(p)
    args, rest = parser.parse_known_args(argv)
    module = modules[args.command]
    if isinstance(module, Exception):
        print(f"error: '{args.command}' is unavailable: {module}", file=sys.stderr)
        return 2
    if rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    try:
        return int(module.run(args) or 0)
    except (OSError, ValueError) as exc:  # a user's bad file or value: one line, no traceback
        print(f"error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
