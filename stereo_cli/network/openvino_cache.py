"""OpenVINO's compiled models kept on disk, so that a later process skips the compile.

OpenVINO compiles a graph for each input size it meets; the compile costs more than a pair's
inference.  A compiled model is exported (`CompiledModel.export_model`) to
`<cache>/<key>.blob`, the key a hash of what the compile depends on: the graph's bytes (its
external weights included), the engine's version, the input shape and the compile settings.
The folder is `$STEREO_DISP_CACHE_DIR`, else `$XDG_CACHE_HOME/stereo-disp/openvino`, else
`~/.cache/stereo-disp/openvino`; `STEREO_DISP_CACHE=off` turns the cache off.

The cache can only make a run faster, never fail it: a blob that does not import (corrupt,
truncated, of another build) is compiled afresh and written again; a folder that cannot be
made or written is skipped; blobs are written under a temporary name and renamed, so a
process reading one while another writes it sees the old whole file or the new whole file.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

from stereo_cli.io.atomic import current_umask

CACHE_DIR_VARIABLE = "STEREO_DISP_CACHE_DIR"
CACHE_SWITCH_VARIABLE = "STEREO_DISP_CACHE"  # 'off' (or 0, no, false): no cache
OFF_VALUES = ("off", "0", "no", "false")
BLOB_SUFFIX = ".blob"
HASH_CHUNK_BYTES = 1 << 20


def cache_folder(environ=os.environ) -> Path | None:
    """Where compiled models are kept, or None when the cache is turned off."""
    if environ.get(CACHE_SWITCH_VARIABLE, "").strip().lower() in OFF_VALUES:
        return None
    if environ.get(CACHE_DIR_VARIABLE):
        return Path(environ[CACHE_DIR_VARIABLE])
    base = environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "stereo-disp" / "openvino"


def graph_files(path: Path) -> list[Path]:
    """The graph's .onnx file and the external-data files beside it that it names."""
    data = path.read_bytes()
    beside = sorted(p for p in path.parent.iterdir()
                    if p.is_file() and p != path and p.suffix in (".weights", ".data", ".bin")
                    and p.name.encode() in data)
    return [path, *beside]


def graph_digest(paths) -> str:
    """sha256 of the files a graph is made of (the .onnx and its external weights), in order."""
    digest = hashlib.sha256()
    for path in paths:
        with open(path, "rb") as handle:
            for chunk in iter(lambda: handle.read(HASH_CHUNK_BYTES), b""):
                digest.update(chunk)
        digest.update(b"\0")
    return digest.hexdigest()


def cache_key(graph_sha256: str, engine_version: str, shape: tuple[int, ...],
              config: dict) -> str:
    """The blob's name: a hash of the graph's bytes, the engine's version, the input shape
    and the compile settings."""
    settings = ";".join(f"{k}={config[k]}" for k in sorted(config))
    text = f"{graph_sha256}|{engine_version}|{'x'.join(map(str, shape))}|{settings}"
    return hashlib.sha256(text.encode()).hexdigest()[:40]


class CompiledModelCache:
    """Blobs of compiled models in one folder (None: nothing is kept)."""

    def __init__(self, folder: Path | None):
        self.folder = folder

    def path(self, key: str) -> Path | None:
        return self.folder / f"{key}{BLOB_SUFFIX}" if self.folder else None

    def read(self, key: str) -> bytes | None:
        """The blob of `key`, or None when there is none or it cannot be read."""
        path = self.path(key)
        try:
            return path.read_bytes() if path else None
        except OSError:
            return None

    def write(self, key: str, blob: bytes) -> bool:
        """Keep `blob` under `key` (atomically); False when the folder cannot take it."""
        path = self.path(key)
        if path is None:
            return False
        temporary = None
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            handle, temporary = tempfile.mkstemp(prefix=f".{key}.", suffix=".tmp",
                                                 dir=path.parent)
            with os.fdopen(handle, "wb") as out:
                out.write(blob)
            os.chmod(temporary, 0o666 & ~current_umask())  # as every file we write
            os.replace(temporary, path)
            return True
        except OSError:
            if temporary and os.path.exists(temporary):
                os.remove(temporary)
            return False


def compiled_with_cache(core, model, device: str, config: dict, cache: CompiledModelCache,
                        key: str):
    """The compiled model: imported from the cache's blob of `key` where it imports, else
    compiled from `model` (and its blob kept)."""
    blob = cache.read(key)
    if blob is not None:
        try:
            return core.import_model(blob, device, config)
        except Exception:  # noqa: BLE001 - any blob that will not import: compile afresh
            pass
    compiled = core.compile_model(model, device, config)
    if cache.folder is not None:
        try:
            exported = compiled.export_model()  # io.BytesIO in OpenVINO 2025-2026
        except Exception:  # noqa: BLE001 - an engine that cannot export: no cache, same run
            return compiled
        cache.write(key, exported.getvalue() if hasattr(exported, "getvalue")
                    else bytes(exported))
    return compiled
