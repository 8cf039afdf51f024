"""Errors that mean "the user gave bad input": the CLI prints them on one line and exits 2."""

import tempfile
from pathlib import Path

__all__ = ["InputError", "check_output"]


class InputError(ValueError):
    """Bad command-line input (file, flag or value); ``str()`` is the whole message."""


def check_output(path: Path, flag: str, *, folder: bool) -> None:
    """Refuse an output path that cannot be created: raise :class:`InputError` naming ``flag``.

    ``folder=True``: ``path`` is a folder to create or reuse; ``False``: a file to write.
    Checked before any work, so a typo costs nothing and leaves nothing behind.
    """
    kind = "folder" if folder else "file"
    if path.exists() and path.is_dir() != folder:
        raise InputError(f"{flag}: {path} exists and is not a {kind}")
    blocked = next((p for p in path.parents if p.exists() and not p.is_dir()), None)
    if blocked is not None:
        raise InputError(f"{flag}: cannot create {path}: {blocked} is a file")
    # Where the first new entry would go: a probe file there (removed on close) finds a
    # read-only or pseudo file system (/proc) that permission bits do not show to root.
    start = path if folder and path.is_dir() else path.parent
    base = next(p for p in (start, *start.parents) if p.exists())
    try:
        with tempfile.TemporaryFile(dir=base):
            pass
    except OSError as exc:
        raise InputError(f"{flag}: cannot create {path}: {base} is not writable "
                         f"({exc.strerror or exc})") from None
