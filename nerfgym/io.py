"""Atomic, versioned artifact I/O shared by every stage.

Every artifact is written to a temporary file in the destination folder and renamed into place,
so a killed process leaves either the old file or the new one, never half of one. JSON artifacts
carry ``{"format": NAME, "format_version": N, "config": {...}}`` and are checked on load.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from nerfgym.errors import ArtifactError

_UMASK = os.umask(0)
os.umask(_UMASK)  # read once: mkstemp makes 0600 files, artifacts get the usual permissions


@contextmanager
def atomic_open(path: str | os.PathLike, fsync: bool = False) -> Iterator[BinaryIO]:
    """A binary file that appears at ``path`` only once the ``with`` block completes (temp file, rename).

    A killed process leaves the old file or the new one. ``fsync`` also survives a power cut, at a
    cost per file that small images need not pay.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            yield f
            if fsync:
                f.flush()
                os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    with atomic_open(path) as f:
        f.write(data)


def atomic_write_npz(path: str | os.PathLike, arrays: dict[str, np.ndarray], compress: bool = False) -> None:
    """Write arrays as an .npz (deflated with ``compress``), atomically, streaming (no copy in memory)."""
    with atomic_open(path, fsync=True) as f:
        (np.savez_compressed if compress else np.savez)(f, **arrays)  # type: ignore[arg-type]


def write_npz_artifact(path: str | os.PathLike, header: dict, arrays: dict[str, np.ndarray],
                       compress: bool = False) -> None:
    """Arrays plus a JSON ``header`` (format, version, config, ...) in one .npz, written atomically."""
    blob = np.frombuffer(json.dumps(header, default=_jsonable).encode(), dtype=np.uint8)
    atomic_write_npz(path, {**arrays, "header": blob}, compress)


def read_npz_artifact(path: str | os.PathLike, fmt: str, version: int, what: str, arrays: bool = True,
                      hint: str = "", skip: tuple[str, ...] = ()) -> tuple[dict, dict[str, np.ndarray]]:
    """(header, arrays) of a file written by :func:`write_npz_artifact`; the format and version are
    checked before any array is read (``arrays=False`` reads none, ``skip`` names arrays not to read).
    ArtifactError names the file."""
    import zipfile

    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(z["header"].tobytes().decode())
            if not isinstance(header, dict) or (header.get("format"), header.get("format_version")) != (fmt, version):
                got = (header.get("format"), header.get("format_version")) if isinstance(header, dict) else (None, None)
                raise ArtifactError(f"{path}: format {got[0]!r} version {got[1]!r}, expected {fmt!r} version "
                                    f"{version}{'; ' + hint if hint else ''}")
            data = {k: z[k] for k in z.files if k != "header" and k not in skip} if arrays else {}
    except FileNotFoundError:
        raise ArtifactError(f"{path}: {what} not found{' (' + hint + ')' if hint else ''}") from None
    except (zipfile.BadZipFile, ValueError, KeyError, EOFError, OSError, UnicodeDecodeError) as e:
        raise ArtifactError(f"{path}: truncated or corrupt {what} ({type(e).__name__}: {e})") from None
    return header, data


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"cannot serialise {type(obj).__name__} to JSON")


def atomic_write_json(path: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically. NumPy arrays become lists."""
    atomic_write_bytes(path, json.dumps(obj, indent=2, default=_jsonable).encode())


def write_artifact(path: str | os.PathLike, fmt: str, version: int, config: dict, payload: dict) -> None:
    """Write a versioned JSON artifact: ``payload`` plus the format header and the producing config."""
    atomic_write_json(path, {"format": fmt, "format_version": version, "config": config, **payload})


def read_artifact(path: str | os.PathLike, fmt: str, version: int) -> dict:
    """Read a JSON artifact written by :func:`write_artifact`, checking its format and version."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ArtifactError(f"{path}: file not found (expected a nerfgym '{fmt}' artifact)") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ArtifactError(f"{path}: not valid JSON ({e}); the file is truncated or corrupt") from None
    if not isinstance(data, dict) or data.get("format") != fmt:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise ArtifactError(f"{path}: field 'format' is {got!r}, expected {fmt!r}")
    if data.get("format_version") != version:
        raise ArtifactError(
            f"{path}: field 'format_version' is {data.get('format_version')!r}, this nerfgym reads "
            f"version {version}; regenerate the file with this version"
        )
    return data


def write_png(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write an RGB uint8 (H, W, 3), a grey uint8 / uint16 (H, W) image as PNG, atomically."""
    import cv2

    if image.ndim == 3:
        image = image[..., ::-1]  # RGB -> OpenCV's BGR, at the file edge only
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(image))
    if not ok:
        raise ArtifactError(f"{path}: PNG encoding failed for array {image.shape} {image.dtype}")
    atomic_write_bytes(path, buf.tobytes())


def read_png(path: str | os.PathLike) -> np.ndarray | None:
    """Read a PNG/JPEG as RGB uint8 (H, W, 3), or a single-channel image at its own bit depth.

    Returns None when the file cannot be decoded. Alpha channels are dropped.
    """
    import cv2

    data = np.fromfile(str(path), dtype=np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if image is None:
        return None
    if image.ndim == 3:
        image = image[..., 2::-1] if image.shape[2] >= 3 else image[..., 0]
    return np.ascontiguousarray(image)


def depth_to_png16(depth: np.ndarray) -> np.ndarray:
    """Depth [m] (H, W) float -> uint16 millimetres, nerfstudio's convention: 0 means unknown."""
    mm = np.where(np.isfinite(depth), np.round(depth * 1000.0), 0.0)
    return np.where((mm > 0) & (mm <= 65535), mm, 0).astype(np.uint16)
