"""Greedy decoding with the numpy network: one scene-script line per step until STOP.

Each step: the command by argmax (START is never a target, so it is never chosen),
then for that command each parameter's bin by argmax — for a two-stage position the
cell first, then the bin inside that cell — and its in-bin fraction by sigmoid. The decoded line is fed back as the next input exactly as training feeds the
true one: command embedding + Fourier features of `codec.normalised_values` + step.
"""

from __future__ import annotations

import numpy as np

from ..model import codec
from .network import NumpyModel


def next_line(command_logits: np.ndarray, head) -> codec.Line:
    """A line from one step's outputs. `head(command, j, cell)` evaluates parameter j's
    head: (bin logits, fraction) for a one-stage parameter; for a two-stage one
    (cell logits, None) when `cell` is None, else (logits of the bins inside that cell, fraction)."""
    logits = np.array(command_logits, np.float64)
    logits[codec.START] = -np.inf
    command = int(np.argmax(logits))
    if command not in codec.PARAMS:
        return codec.Line(command)
    params = codec.PARAMS[command]
    bins, fracs = np.zeros(len(params), np.int64), np.zeros(len(params))
    for j, p in enumerate(params):
        first, fracs[j] = head(command, j, None)
        bins[j] = int(np.argmax(first))
        if p.cell:
            inside, fracs[j] = head(command, j, int(bins[j]))
            bins[j] = bins[j] * p.fine + int(np.argmax(inside))
    fracs = np.nan_to_num(fracs, nan=0.5)  # broken weights must not write NaN into a script
    return codec.decode_step(command, bins, fracs)


def line_values(line: codec.Line) -> np.ndarray:
    """(MAX_PARAMS,) the line's parameters as positions in [0, 1] of their ranges, as training feeds them."""
    commands = np.array([line.command])
    bins = np.zeros((1, codec.MAX_PARAMS), np.int64)
    fracs = np.zeros((1, codec.MAX_PARAMS), np.float32)
    for j, (param, value) in enumerate(zip(codec.PARAMS.get(line.command, ()), line.values)):
        bins[0, j], fracs[0, j] = param.encode(value)
    return codec.normalised_values(commands, bins, fracs)[0]


def greedy_decode(model: NumpyModel, tokens: np.ndarray, max_len: int | None = None,
                  on_line=None) -> list[codec.Line]:
    """The entity lines the network writes for these encoder tokens (START and STOP left out).

    At most `max_len` decoder steps (the config's max_len when None): a network that
    never writes STOP still ends. `on_line(lines so far, steps)` after each decoded line
    (progress; an exception it raises stops decoding)."""
    steps = min(max_len or model.max_len, model.max_len)
    state = model.start(tokens, steps)
    lines: list[codec.Line] = []
    line = codec.Line(codec.START)
    for _ in range(steps):
        hidden = model.step(state, line.command, line_values(line))
        line = next_line(model.command_logits(hidden), lambda c, j, cell: model.head(c, j, cell, hidden))
        if line.command == codec.STOP:
            break
        lines.append(line)
        if on_line is not None:
            on_line(len(lines), steps)
    return lines
