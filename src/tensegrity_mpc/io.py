"""Atomic file output: a file appears complete under its name, or not at all."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def temporary_path_beside(path: Path) -> Path:
    """A new, empty temporary file in ``path``'s folder (created), with ``path``'s suffix."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(
        prefix=f".{path.stem}.", suffix=f".partial{path.suffix}", dir=path.parent
    )
    os.close(handle)
    # mkstemp makes the file private; give it the permissions of a normally created file.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(name, 0o666 & ~umask)
    return Path(name)


@contextlib.contextmanager
def atomic_output_path(path: Path | str) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    The temporary name keeps the suffix (writers pick formats by it). On an exception the
    temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    temporary = temporary_path_beside(path)
    try:
        yield temporary
        os.replace(temporary, path)
    finally:
        if temporary.exists():
            temporary.unlink()


def write_text_atomic(path: Path | str, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_output_path(path) as temporary:
        temporary.write_text(text, encoding="utf-8")


def write_json_atomic(path: Path | str, data: Any) -> None:
    """Write ``data`` as indented JSON to ``path`` atomically."""
    write_text_atomic(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def read_json_record(path: Path) -> dict | None:
    """The JSON object in ``path``, or ``None`` when the file is damaged (truncated, not
    UTF-8, not JSON, not an object): for files a crash may have left half-written."""
    try:
        value = json.loads(Path(path).read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        return None
    return value if isinstance(value, dict) else None


def set_aside(path: Path) -> Path:
    """Rename a damaged file to ``NAME.damaged`` (kept for inspection, out of the way);
    returns the new path."""
    target = Path(path).with_name(Path(path).name + ".damaged")
    os.replace(path, target)
    return target


def check_output_folder(path: Path) -> None:
    """Refuse, before any work, an output folder that could not be created or written:
    a file in its place or on its way, or a folder this process may not write in."""
    from tensegrity_mpc.errors import UserError

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UserError(f"output folder {path} is a file")
    existing = path
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise UserError(f"output folder {path} cannot be created: {existing} is a file")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise UserError(f"output folder {path} cannot be written: no permission in {existing}")
