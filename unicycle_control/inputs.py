"""Checks of the files a user hands the tools and the nodes (parameters
files, bags), shared so that each refusal is written once: a FIFO, a device
or a directory is refused before it is opened (reading one would hang or never
end), a binary file is named as such, and nothing is read without a size
bound."""
from __future__ import annotations

import os
import stat
from pathlib import Path

#: Largest parameters file read [bytes] (the generated ones are ~5 kB).
MAX_TEXT_BYTES = 16 * 1024 * 1024


class InputFileError(ValueError):
    """The file cannot be used (message is one line naming the file)."""


def regular_file(path: str | Path, what: str) -> Path:
    """``path`` if it is a regular file (symlinks followed); InputFileError
    naming ``what`` and the path otherwise (missing, FIFO, device, directory)."""
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise InputFileError(f"{what} not found: {path}") from None
    except OSError as exc:
        raise InputFileError(f"cannot read {what} {path}: {exc.strerror}") from None
    if not stat.S_ISREG(mode):
        kind = ("a directory" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode)
                else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "not a regular file")
        raise InputFileError(f"{what} {path} is {kind}, not a regular file")
    return path


def read_text(path: str | Path, what: str, limit: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of a regular file of at most ``limit`` bytes;
    InputFileError (one line naming the file) for anything else."""
    path = regular_file(path, what)
    try:
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise InputFileError(f"cannot read {what} {path}: {exc.strerror}") from None
    if len(data) > limit:
        raise InputFileError(f"{what} {path} is larger than {limit // (1024 * 1024)} MiB")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(f"{what} {path} is not a text file (byte {exc.start} is not UTF-8)") from None
    if "\0" in text:
        raise InputFileError(f"{what} {path} is not a text file (it holds NUL bytes)")
    return text
