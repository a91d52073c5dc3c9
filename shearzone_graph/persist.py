"""Persistence: atomic file writes, plain JSON values, and the checkpoint file format.

Everything the package writes to disk goes through here: the CLI's outputs
(``result.json``, CSV tables, figures), the result store's JSON columns and
run keys, and checkpoints of a running simulation.

* :func:`atomic_write` writes through a temporary sibling and ``os.replace``,
  so a reader (or a crash) never sees half a file. A path that is a symbolic
  link is written through: :func:`write_target` resolves it, and the target is
  replaced (beside it, in its own folder), while the link stays a link.
* :func:`json_value` turns numpy scalars, arrays and tuples into plain JSON
  values, with non-finite floats as ``null`` (strict JSON has no NaN);
  :func:`canonical_json` is the one canonical text of a value (sorted keys,
  no spaces), from which run keys and scene words are hashed.
* A checkpoint is an ``.npz`` archive of plain numeric arrays plus one JSON
  document (``meta``). It is read with ``allow_pickle=False`` always: a file
  that is not one of ours gets a one-line :class:`CheckpointError` and is
  never unpickled.
"""

from __future__ import annotations

import json
import math
import os
import secrets
import stat
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

import numpy as np

__all__ = ["atomic_write", "atomic_writer", "write_target", "json_value", "canonical_json", "CheckpointError",
           "write_checkpoint", "read_checkpoint", "CHECKPOINT_FORMAT", "CHECKPOINT_VERSION"]

CHECKPOINT_FORMAT = "shearzone-graph checkpoint"
CHECKPOINT_VERSION = 1
# A checkpoint's JSON document is a few kilobytes per thousand bands; anything
# far larger is not one of ours.
_MAX_META_CHARS = 200_000_000


def write_target(path: str | os.PathLike) -> Path:
    """The file a write to ``path`` replaces: ``path`` itself, or the final target of the
    symbolic link(s) it is.

    A link is written through, never replaced by a regular file: the new content goes to
    a temporary file beside the target and is renamed onto the target, so the link stays
    a link and every other name of the target sees the new content.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    Path
        ``path`` when it is not a symbolic link, else the link's target (absolute; a link
        whose target does not exist yet gives the path where the target is made).

    Examples
    --------
    >>> import tempfile, os
    >>> d = tempfile.mkdtemp(); os.symlink("real.json", os.path.join(d, "link.json"))
    >>> write_target(os.path.join(d, "link.json")).name
    'real.json'
    """
    path = Path(path)
    return Path(os.path.realpath(path)) if path.is_symlink() else path


@contextmanager
def atomic_writer(path: str | os.PathLike, mode: str = "wb") -> Iterator[IO]:
    """A file handle on a temporary sibling of ``path``, renamed onto ``path`` on success.

    Parameters
    ----------
    path : str or path-like
        The file to (re)write; its folder must exist. A symbolic link is written
        through (:func:`write_target`): its target is replaced, the link stays a link.
    mode : {"wb", "w"}

    Yields
    ------
    file object

    Notes
    -----
    The temporary file is flushed and fsync'ed before ``os.replace``, so after
    a crash the path holds either the old or the new content, never a mix. It
    has a short name of its own (``.tmp-`` and random letters, created
    exclusively, so no other file is ever written over), whatever the length of
    ``path``'s name. If the block raises, the temporary file is removed and
    ``path`` is untouched. A file that is replaced keeps its permission bits.
    """
    path = write_target(path)
    try:
        mode_bits = stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        mode_bits = None
    while True:
        tmp = path.with_name(f".tmp-{secrets.token_hex(6)}")
        try:   # 0o666 less the umask, as open() would give the file
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            break
        except FileExistsError:   # pragma: no cover - 48 random bits
            continue
    try:
        with open(fd, mode) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        if mode_bits is not None:
            os.chmod(tmp, mode_bits)
        os.replace(tmp, path)
    finally:
        if os.path.lexists(tmp):
            tmp.unlink()


def atomic_write(path: str | os.PathLike, data: bytes | str) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_writer`).

    Parameters
    ----------
    path : str or path-like
        The file to (re)write; its folder must exist.
    data : bytes or str
        The whole content (text is written in the platform's default encoding).

    Examples
    --------
    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "x.txt")
    >>> atomic_write(p, "done\\n"); open(p).read()
    'done\\n'
    """
    with atomic_writer(path, "wb" if isinstance(data, bytes) else "w") as fh:
        fh.write(data)


def json_value(v):
    """``v`` as plain JSON values; non-finite floats become ``None``.

    Parameters
    ----------
    v : object
        Nested dicts, lists, tuples, numpy arrays and scalars, and plain values.

    Returns
    -------
    object
        The same structure with dict keys as strings, arrays and tuples as
        lists, numpy scalars as Python scalars and NaN/inf as ``None``.

    Examples
    --------
    >>> json_value({"a": np.float64("nan"), "b": (np.int64(2), np.array([0.5]))})
    {'a': None, 'b': [2, [0.5]]}
    """
    if isinstance(v, dict):
        return {str(k): json_value(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_value(x) for x in v]
    if isinstance(v, np.ndarray):
        return json_value(v.tolist())
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    return v


def canonical_json(obj) -> str:
    """The canonical JSON text of ``obj``: sorted keys, no spaces, no NaN.

    Parameters
    ----------
    obj : object
        Plain JSON values (see :func:`json_value`).

    Returns
    -------
    str

    Raises
    ------
    ValueError
        ``obj`` holds a non-finite float.

    Examples
    --------
    >>> canonical_json({"b": 1, "a": [1.5, None]})
    '{"a":[1.5,null],"b":1}'
    """
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


# --- checkpoints ------------------------------------------------------------------------
class CheckpointError(ValueError):
    """A checkpoint file cannot be used; the one-line message says why."""


def write_checkpoint(path: str | os.PathLike, meta: dict, arrays: dict) -> None:
    """Write a checkpoint atomically: ``meta`` as JSON beside plain numeric ``arrays``.

    Parameters
    ----------
    path : str or path-like
    meta : dict
        JSON-ready state; the format name and version are added.
    arrays : dict of str to ndarray
        Numeric arrays (no object arrays: they would need pickle to read).
    """
    doc = dict(meta, format=CHECKPOINT_FORMAT, format_version=CHECKPOINT_VERSION)
    with atomic_writer(path) as fh:
        np.savez(fh, meta=np.array(json.dumps(doc)), **arrays)


def read_checkpoint(path: str | os.PathLike) -> tuple[dict, dict]:
    """Read a checkpoint written by :func:`write_checkpoint`, never unpickling anything.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    meta : dict
        The JSON document.
    arrays : dict of str to ndarray
        Every other member of the archive.

    Raises
    ------
    CheckpointError
        The file cannot be read, is not an ``.npz`` archive, is damaged, or
        was not written by shearzone-graph (or by a newer format version).
    """
    where = f"checkpoint {str(path)!r}"
    try:
        with open(path, "rb") as fh:
            head = fh.read(4)
        if not zipfile.is_zipfile(path):
            if head == b"PK\x03\x04":  # a zip archive's start without its end
                raise CheckpointError(f"{where} is damaged or truncated")
            raise CheckpointError(f"{where} is not a shearzone-graph checkpoint "
                                  "(not an .npz archive)")
    except OSError as exc:
        raise CheckpointError(f"{where} cannot be read: {exc.strerror or exc}") from None
    try:
        with np.load(path, allow_pickle=False) as z:
            if "meta" not in z.files:
                raise CheckpointError(f"{where} was not written by shearzone-graph "
                                      "(no meta record)")
            raw = z["meta"]
            if raw.dtype.kind != "U" or raw.shape != () or raw.dtype.itemsize > 4 * _MAX_META_CHARS:
                raise CheckpointError(f"{where} was not written by shearzone-graph "
                                      "(meta record is not text)")
            meta = json.loads(str(raw))
            arrays = {k: z[k] for k in z.files if k != "meta"}
    except CheckpointError:
        raise
    except json.JSONDecodeError:
        raise CheckpointError(f"{where} was not written by shearzone-graph "
                              "(meta record is not JSON)") from None
    except ValueError as exc:
        # numpy refuses object arrays with a hint at allow_pickle: not ours, and never loaded
        if "pickle" in str(exc):
            raise CheckpointError(f"{where} was not written by shearzone-graph (holds "
                                  "object data, which is never loaded)") from None
        raise CheckpointError(f"{where} is damaged or truncated") from None
    except (OSError, EOFError, zipfile.BadZipFile, KeyError, RuntimeError):
        raise CheckpointError(f"{where} is damaged or truncated") from None
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{where} was not written by shearzone-graph")
    fv = meta.get("format_version")
    if not isinstance(fv, int) or fv > CHECKPOINT_VERSION:
        raise CheckpointError(f"{where} has format_version {fv!r}, newer than this version "
                              f"understands ({CHECKPOINT_VERSION})")
    return meta, arrays
