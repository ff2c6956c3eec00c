"""`read_cloud`: one entry point that picks the reader by the file's extension."""

from __future__ import annotations

from pathlib import Path

from .aria import read_csv
from .cloud import CloudReadError, PointCloud
from .optional import read_e57, read_las
from .pcd import read_pcd
from .ply import read_ply
from .text import read_text

_READERS = {
    ".ply": read_ply,
    ".pcd": read_pcd,
    ".csv.gz": read_csv,
    ".csv": read_csv,
    ".xyz": read_text,
    ".txt": read_text,
    ".pts": read_text,
    ".xyz.gz": read_text,
    ".txt.gz": read_text,
    ".las": read_las,
    ".laz": read_las,
    ".e57": read_e57,
}
SUPPORTED_EXTENSIONS = tuple(_READERS)


def cloud_extension(path) -> str | None:
    """The supported extension a file name ends with (longest first, so '.csv.gz' wins), or None."""
    name = Path(path).name.lower()
    return next((ext for ext in sorted(_READERS, key=len, reverse=True) if name.endswith(ext)), None)


def read_cloud(path, **options) -> PointCloud:
    """Read a scan into a PointCloud; any unreadable input is a one-line CloudReadError.

    Options go to the format's reader (e.g. max_inv_dist_std=, max_dist_std= for Aria CSV).
    """
    path = Path(path)
    ext = cloud_extension(path)
    if ext is None:
        raise CloudReadError(path, f"unknown point-cloud extension {''.join(path.suffixes) or '(none)'!r}; "
                             f"supported: {' '.join(SUPPORTED_EXTENSIONS)}")
    if not path.is_file():
        raise CloudReadError(path, "no such file" if not path.exists() else "not a file")
    if path.stat().st_size == 0:
        raise CloudReadError(path, "empty file")
    try:
        return _READERS[ext](path, **options)
    except CloudReadError:
        raise
    except MemoryError:
        raise CloudReadError(path, "not enough memory to read it") from None
    except (OSError, ValueError, UnicodeError) as error:  # a reader's blind spot stays one line
        raise CloudReadError(path, f"cannot read it ({type(error).__name__}: {error})") from None


# The command lines' reader options, defined once for `predict` and `reconstruct`.

def add_reader_arguments(parser) -> None:
    from .aria import MAX_DIST_STD, MAX_INV_DIST_STD

    parser.add_argument("--max-inv-dist-std", type=float, default=MAX_INV_DIST_STD, metavar="V",
                        help=f"Aria semi-dense CSV: keep points with inv_dist_std <= V (default {MAX_INV_DIST_STD}, "
                             "SceneScript's)")
    parser.add_argument("--max-dist-std", type=float, default=MAX_DIST_STD, metavar="V",
                        help=f"Aria semi-dense CSV: keep points with dist_std <= V (default {MAX_DIST_STD})")


def reader_options(args) -> dict:
    """What `add_reader_arguments` parsed, as keyword arguments for `read_cloud`."""
    return {"max_inv_dist_std": args.max_inv_dist_std, "max_dist_std": args.max_dist_std}


def reader_flags(args) -> list[str]:
    """The same options as command-line flags, for a child process."""
    return ["--max-inv-dist-std", repr(args.max_inv_dist_std), "--max-dist-std", repr(args.max_dist_std)]
