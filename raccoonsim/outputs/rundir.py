"""A run directory's contract: its manifest (what a run wrote there) and its lock.

A run directory (``DIR/``, and ``DIR.partial/`` while the run goes) holds a manifest,
``.raccoonsim-run.json``: ``{"raccoonsim_run": 1, "run_id": ..., "version": ..., "dirs": [...],
"files": [...]}``, the paths (relative, ``/``-separated) of every directory and file a run (or
``raccoonsim report`` and ``plot control``, writing into it) created there. A name is claimed
in the manifest *before* the file is written, so a killed process never leaves a file of its
own that the manifest does not name. The temporary names a writer uses on the way
(``name.tmp``, ``.name.tmp`` beside ``name``) belong to ``name``.

:func:`foreign` finds the first path in a directory that no run wrote; :func:`remove` deletes
what the manifest names and nothing else. :class:`RunLock` is an exclusive lock (``fcntl``) on
``.DIR.raccoonsim-lock`` beside ``DIR``, held by the one run that may write ``DIR`` and
``DIR.partial``.
"""

from __future__ import annotations

import errno
import json
import os
import uuid
from pathlib import Path
from typing import Any

from .._version import __version__
from ..errors import ScenarioError

MANIFEST = ".raccoonsim-run.json"


def _variants(rel: str) -> tuple[str, ...]:
    head, _, name = rel.rpartition("/")
    prefix = head + "/" if head else ""
    return rel, rel + ".tmp", f"{prefix}.{name}.tmp"


def read_manifest(run_dir: Path) -> dict[str, Any] | None:
    """The manifest of ``run_dir`` (None if it has none or it is not a run's)."""
    try:
        data = json.loads((Path(run_dir) / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("raccoonsim_run") != 1:
        return None
    data.setdefault("dirs", [])
    data.setdefault("files", [])
    return data


def _write_manifest(run_dir: Path, data: dict[str, Any]) -> None:
    path = Path(run_dir) / MANIFEST
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(json.dumps(data, indent=1) + "\n")
    os.replace(tmp, path)


def create(run_dir: Path) -> dict[str, Any]:
    """Make ``run_dir`` (and its parents) a run directory with a fresh manifest; an existing
    manifest is kept (the run it names goes on)."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    data = read_manifest(run_dir)
    if data is None:
        data = {"raccoonsim_run": 1, "run_id": uuid.uuid4().hex, "version": __version__, "dirs": [], "files": []}
        _write_manifest(run_dir, data)
    return data


def claim(run_dir: Path, *names: str, dirs: tuple[str, ...] = ()) -> None:
    """Record in ``run_dir``'s manifest that a run writes ``names`` (files) and ``dirs`` there
    (created first if it has none); call before writing them."""
    run_dir = Path(run_dir)
    data = read_manifest(run_dir) or create(run_dir)
    new_d = [d for d in dirs if d not in data["dirs"]]
    have = set(data["files"])
    new_f = [n for n in names if n not in have]
    if new_d or new_f:
        data["dirs"] += new_d
        data["files"] += new_f
        _write_manifest(run_dir, data)


def claim_if_run_dir(path: Path) -> None:
    """``path`` is about to be written: if its folder is a run directory, the file is the run's."""
    path = Path(path)
    if read_manifest(path.parent) is not None:
        claim(path.parent, path.name)


def release(run_dir: Path, names: list[str] | None = None, dirs: list[str] | None = None) -> None:
    """Drop ``names`` and ``dirs`` from the manifest (they have been removed)."""
    data = read_manifest(run_dir)
    if data is None:
        return
    gone_f, gone_d = set(names or ()), set(dirs or ())
    data["files"] = [n for n in data["files"] if n not in gone_f]
    data["dirs"] = [d for d in data["dirs"] if d not in gone_d]
    _write_manifest(run_dir, data)


def _owned(data: dict[str, Any] | None) -> tuple[set[str], set[str]]:
    files = {MANIFEST, MANIFEST + ".tmp"}
    if data is not None:
        for n in data["files"]:
            files.update(_variants(n))
    return files, set(data["dirs"]) if data is not None else set()


def foreign(run_dir: Path) -> str | None:
    """The first path (relative) in ``run_dir`` that no run wrote, or None: absent, empty,
    or holding only what its manifest names. A folder with anything but no manifest is
    foreign throughout."""
    run_dir = Path(run_dir)
    if not run_dir.exists() and not run_dir.is_symlink():
        return None
    if run_dir.is_symlink() or not run_dir.is_dir():
        return "."
    files, dirs = _owned(read_manifest(run_dir))

    def first(d: Path, rel: str) -> str:  # the first file in a folder no run made (to name it)
        for p in sorted(d.iterdir()):
            return first(p, f"{rel}/{p.name}") if p.is_dir() and not p.is_symlink() else f"{rel}/{p.name}"
        return rel + "/"

    def walk(d: Path, prefix: str) -> str | None:
        for p in sorted(d.iterdir()):
            rel = prefix + p.name
            if p.is_dir() and not p.is_symlink():
                if rel not in dirs:
                    return first(p, rel)
                bad = walk(p, rel + "/")
                if bad is not None:
                    return bad
            elif rel not in files:
                return rel
        return None

    return walk(run_dir, "")


def remove(run_dir: Path) -> bool:
    """Delete what ``run_dir``'s manifest names (files, then its folders if empty, then the
    manifest and the directory itself if nothing else is left). Returns whether it is gone."""
    run_dir = Path(run_dir)
    if not run_dir.exists():
        return True
    if run_dir.is_symlink() or not run_dir.is_dir():
        return False
    data = read_manifest(run_dir)
    if data is None:
        try:
            run_dir.rmdir()  # an empty folder only
        except OSError:
            return False
        return True
    for n in data["files"]:
        for v in _variants(n):
            p = run_dir / v
            if p.is_symlink() or p.is_file():
                p.unlink(missing_ok=True)
    for d in sorted(data["dirs"], key=lambda s: s.count("/"), reverse=True):
        try:
            (run_dir / d).rmdir()
        except OSError:
            pass
    try:
        (run_dir / (MANIFEST + ".tmp")).unlink(missing_ok=True)
        if any(p.name != MANIFEST for p in run_dir.iterdir()):
            return False
        (run_dir / MANIFEST).unlink(missing_ok=True)
        run_dir.rmdir()
    except OSError:
        return False
    return True


def lock_path(out_dir: Path) -> Path:
    out_dir = Path(out_dir)
    return out_dir.with_name(f".{out_dir.name}.raccoonsim-lock")


class RunLock:
    """The exclusive right to write ``out_dir`` and ``out_dir.partial`` (``fcntl.flock`` on
    :func:`lock_path`, taken without waiting): a second run on the same directory is refused
    with a :class:`ScenarioError`. The lock file is removed on release; a stale one (a killed
    run's) holds no lock and is taken over."""

    def __init__(self, out_dir: Path):
        self.out_dir = Path(out_dir)
        self.path = lock_path(self.out_dir)
        self.fd: int | None = None

    def acquire(self) -> "RunLock":
        import fcntl

        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise ScenarioError(str(self.out_dir), None,
                                    f"cannot write beside --out in {self.path.parent}: "
                                    f"{exc.strerror or exc}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    try:
                        holder = self.path.read_text().strip()
                    except OSError:
                        holder = ""
                    who = f" (process {holder})" if holder.isdigit() else ""
                    raise ScenarioError(str(self.out_dir), None,
                                        f"another raccoonsim run is writing to this --out{who}; "
                                        f"wait for it to end or choose another directory") from None
                raise
            try:  # the file may have been removed by its last holder between open and flock
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except OSError:
                same = False
            if not same:
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            os.write(fd, str(os.getpid()).encode())
            self.fd = fd
            return self

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)
        except OSError:
            pass
        os.close(self.fd)
        self.fd = None

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc: Any) -> None:
        self.release()


def no_space(exc: BaseException | None) -> bool:
    """``exc`` (or what caused it) is a full disk or an exceeded quota."""
    seen = 0
    while exc is not None and seen < 10:
        if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
            return True
        text = str(exc)
        if "No space left on device" in text or "Disk quota exceeded" in text:
            return True
        exc = exc.__cause__ or exc.__context__
        seen += 1
    return False
