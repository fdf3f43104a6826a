"""Safe file access: readers that turn every malformed input into one :class:`FormatError`, writers that
never leave a half-written file or folder where a reader would accept it.

Output folders (a run, an episode, a report, a sweep's job) are built in a hidden temporary sibling
(``.NAME.partial-XXXX``) and renamed into place when complete, with a manifest, ``MANIFEST.json``,
written last inside the temporary folder::

    {"format": "tmm_prob.manifest", "kind": "result", "complete": true,
     "config_hash": "<sha256 of the canonical config JSON>", "files": {"config.json": 1234, ...}}

A reader calls :func:`read_manifest` first: a folder without a manifest (interrupted, or written by hand),
of another kind, or whose listed files are missing or changed size (something was written into it
afterwards) is refused with a one-line :class:`FormatError`, and the reader reads only the files the
manifest lists — so a stale file left by an older run is never mixed in.  An interrupted writer leaves
only its hidden ``.partial`` folder, which no reader looks at.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ..errors import FormatError, ValidationError

__all__ = ["MANIFEST_NAME", "atomic_directory", "check_output_dir", "config_hash", "move_into_place", "read_json",
           "read_manifest", "read_text", "same_output", "seal_directory", "write_json_atomic", "write_text_atomic"]

MANIFEST_NAME = "MANIFEST.json"
_MANIFEST_FORMAT = "tmm_prob.manifest"
#: Largest text file a reader accepts (a guard against reading a huge binary by mistake), bytes.
MAX_TEXT_BYTES = 1 << 30


def _first_line(exc: BaseException) -> str:
    text = str(exc)
    return text.splitlines()[0] if text else type(exc).__name__


def read_text(path: str | Path, what: str = "file") -> str:
    """The UTF-8 text of ``path``; any failure (missing, a folder, unreadable, binary) is a :class:`FormatError`."""
    path = Path(path)
    try:
        if path.is_dir():
            raise FormatError(f"{what} {path} is a directory, not a file")
        if not path.is_file():
            raise FormatError(f"{what} {path}: No such file")
        if path.stat().st_size > MAX_TEXT_BYTES:
            raise FormatError(f"{what} {path} is larger than {MAX_TEXT_BYTES} bytes")
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise FormatError(f"{what} {path} is not UTF-8 text (a binary file?)") from None
    except OSError as exc:
        raise FormatError(f"cannot read {what} {path}: {exc.strerror or _first_line(exc)}") from None


def read_json(path: str | Path, what: str = "file") -> Any:
    """The parsed JSON of ``path``; unreadable, not JSON or nested too deeply: :class:`FormatError`."""
    text = read_text(path, what)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(f"{what} {path} is not valid JSON: {exc}") from None
    except RecursionError:
        raise FormatError(f"{what} {path} is nested too deeply to be a tmm_prob file") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise FormatError(f"{what} {path} is not valid JSON: {_first_line(exc)}") from None


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename (all or nothing)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json_atomic(path: str | Path, data: Any, indent: int | None = 1) -> Path:
    """:func:`write_text_atomic` of ``data`` as JSON (non-finite floats as JSON-incompatible names are refused)."""
    return write_text_atomic(path, json.dumps(data, indent=indent, default=float))


def config_hash(config: Any) -> str:
    """SHA-256 of ``config`` as canonical JSON (sorted keys): equal configs, equal hashes."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def check_output_dir(path: str | Path, overwrite: bool = False, field: str = "out") -> Path:
    """Check, before any work, that an output folder can be written at ``path``.

    Refused with a :class:`ValidationError` naming ``field``: an existing file; an existing non-empty
    folder unless ``overwrite``; a parent that is a file or cannot be written.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValidationError(f"{field} {str(path)!r} is an existing file, not a folder")
    if path.is_dir() and any(path.iterdir()) and not overwrite:
        raise ValidationError(f"{field} {str(path)!r} already exists and is not empty: pass --overwrite "
                              "(overwrite=True) to replace it, or choose another folder")
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise ValidationError(f"{field} {str(path)!r}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValidationError(f"{field} {str(path)!r}: the folder {parent} is not writable")
    return path


def same_output(path: str | Path, kind: str | tuple[str, ...], config: Any) -> bool:
    """Whether ``path`` is a complete output folder of ``kind`` written from the same ``config`` (its hash):
    rewriting it reproduces it, so it may be replaced without ``overwrite``."""
    try:
        return read_manifest(path, kind, check_files=False).get("config_hash") == config_hash(config)
    except FormatError:
        return False


def _listing(directory: Path) -> dict[str, int]:
    files = {}
    for p in sorted(directory.rglob("*")):
        if p.is_file() and p.name != MANIFEST_NAME:
            files[p.relative_to(directory).as_posix()] = p.stat().st_size
    return files


def move_into_place(src: Path, target: Path, overwrite: bool, field: str = "out") -> None:
    """Rename the finished folder ``src`` to ``target`` (a sibling): an empty ``target`` is replaced, a
    non-empty one only with ``overwrite`` (moved aside, then removed once ``src`` is in place)."""
    if target.exists():
        if target.is_dir() and not any(target.iterdir()):
            target.rmdir()
        elif not overwrite:  # appeared while we worked
            raise ValidationError(f"{field} {str(target)!r} appeared while it was being written; nothing was replaced")
    if target.exists():
        old = target.parent / f".{target.name}.old-{uuid.uuid4().hex[:8]}"
        os.replace(target, old)
        os.replace(src, target)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(src, target)


@contextmanager
def atomic_directory(target: str | Path, kind: str, config: Any = None, overwrite: bool = False,
                     field: str = "out") -> Iterator[Path]:
    """Build an output folder in a temporary sibling; rename it to ``target`` with its manifest when complete.

    Yields the temporary folder to write into.  On success the manifest (``kind``, the hash of
    ``config``, every file with its size) is written last and the folder renamed into place; an
    existing ``target`` is replaced only with ``overwrite`` (checked before the work, see
    :func:`check_output_dir`).  On any exception, Ctrl-C included, the temporary folder is removed and
    ``target`` is left as it was.
    """
    target = Path(target)
    check_output_dir(target, overwrite, field)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=target.parent))
    try:
        yield tmp
        manifest = {"format": _MANIFEST_FORMAT, "kind": kind, "complete": True,
                    "config_hash": None if config is None else config_hash(config), "files": _listing(tmp)}
        with open(tmp / MANIFEST_NAME, "w", encoding="utf-8") as fh:
            json.dump(manifest, fh, indent=1)
            fh.flush()
            os.fsync(fh.fileno())
        move_into_place(tmp, target, overwrite, field)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def seal_directory(directory: str | Path, kind: str, config: Any = None) -> Path:
    """Write the manifest of a folder assembled by other means (by hand, by a converter), declaring it
    complete as it is now: its files and their sizes.  Returns the manifest's path."""
    d = Path(directory)
    if not d.is_dir():
        raise ValidationError(f"directory {str(d)!r} is not a folder")
    manifest = {"format": _MANIFEST_FORMAT, "kind": kind, "complete": True,
                "config_hash": None if config is None else config_hash(config), "files": _listing(d)}
    return write_json_atomic(d / MANIFEST_NAME, manifest)


def read_manifest(directory: str | Path, kind: str | tuple[str, ...], check_files: bool = True) -> dict:
    """The manifest of a complete output folder of ``kind`` (or one of several kinds); anything else is a
    one-line :class:`FormatError`.

    With ``check_files`` every listed file must be there with its recorded size.
    """
    kinds = (kind,) if isinstance(kind, str) else tuple(kind)
    kind = " or ".join(kinds)
    d = Path(directory)
    if not d.is_dir():
        raise FormatError(f"{d} is not a {kind} folder (no such folder)")
    path = d / MANIFEST_NAME
    if not path.is_file():
        raise FormatError(f"{d} is not a complete tmm_prob {kind} folder: no {MANIFEST_NAME} (the run that "
                          "wrote it was interrupted, or it was not written by this version of tmm_prob)")
    data = read_json(path, "manifest")
    if not isinstance(data, dict) or data.get("format") != _MANIFEST_FORMAT or data.get("complete") is not True:
        raise FormatError(f"{path}: not a complete tmm_prob manifest (field 'format' or 'complete')")
    if data.get("kind") not in kinds:
        raise FormatError(f"{d} holds a {data.get('kind')!r}, not a {kind!r} (field 'kind' of {MANIFEST_NAME})")
    files = data.get("files")
    if not isinstance(files, dict) or not all(isinstance(k, str) and isinstance(v, int) for k, v in files.items()):
        raise FormatError(f"{path}: field 'files' must map file names to sizes")
    if check_files:
        for name, size in files.items():
            p = d / name
            if not p.is_file():
                raise FormatError(f"{d} is incomplete: {name} (listed in {MANIFEST_NAME}) is missing")
            if p.stat().st_size != size:
                raise FormatError(f"{d}: {name} changed after the folder was written "
                                  f"({p.stat().st_size} bytes, {size} recorded) — refusing a mixed folder")
    return data
