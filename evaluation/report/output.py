"""The output folder of a run, written atomically.

Everything goes to a hidden temporary sibling folder that is renamed to the
requested name only once every file is written (:class:`OutputFolder`), so an
interrupted (Ctrl-C, SIGTERM) or failed run never leaves a folder that looks
complete. A run replaces an earlier one only when the earlier folder's
manifest lists every file in it: files a user put there are never removed. A
lock beside the folder keeps two runs from writing it at once.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
import signal
import tempfile
import threading
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from evaluation.report.manifest import MANIFEST, WRITTEN_BY, listed_files

try:
    import fcntl
except ImportError:  # Windows
    fcntl = None  # type: ignore[assignment]

__all__ = ["OutputFolder", "OutputFolderError", "Terminated", "check_output_folder"]


class OutputFolderError(ValueError):
    """``--out`` cannot receive a run's output (a usage error: exit code 2)."""


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived while an :class:`OutputFolder` was open; it cleans up as on Ctrl-C."""

    exit_code = 128 + signal.SIGTERM

    def __str__(self) -> str:
        return "terminated (SIGTERM)"


def _tool_files(path: Path) -> list[str]:
    """The files of the earlier output ``path``, checked against its manifest.

    Returns
    -------
    list of str
        Relative paths listed in the manifest (existing or not).

    Raises
    ------
    OutputFolderError
        Unless ``path`` holds a manifest written by ``spd-eval`` that lists
        every file now in it.
    """
    where = repr(str(path))
    remedy = "nothing was removed; choose another --out, or empty or delete the folder yourself"
    manifest = path / MANIFEST
    if not manifest.is_file():
        raise OutputFolderError(
            f"output folder {where} exists and is not an spd-eval output folder (no "
            f"{MANIFEST}); {remedy}"
        )
    try:
        record = json.loads(manifest.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise OutputFolderError(
            f"output folder {where} has an unreadable {MANIFEST} ({exc}); {remedy}"
        ) from None
    listed = record.get("output_files") if isinstance(record, dict) else None
    ok = (
        isinstance(record, dict)
        and record.get("written_by") == WRITTEN_BY
        and isinstance(listed, list)
        and all(isinstance(name, str) for name in listed)
    )
    if not ok:
        raise OutputFolderError(
            f"output folder {where} has a {MANIFEST} that does not list the files spd-eval "
            f"wrote there (written by something else, by an older spd-eval or edited); {remedy}"
        )
    unsafe = [
        name for name in listed
        if not name or Path(name).is_absolute() or ".." in Path(name).parts or "\\" in name
    ]
    if unsafe:
        raise OutputFolderError(
            f"output folder {where} has a {MANIFEST} listing paths outside the folder "
            f"{unsafe[:3]}; {remedy}"
        )
    parents = {p.as_posix() for name in listed for p in Path(name).parents}
    folders = {
        (Path(root) / d).relative_to(path).as_posix()
        for root, dirs, _ in os.walk(path)
        for d in dirs
        if not (Path(root) / d).is_symlink()
    }
    unlisted = set(listed_files(path)) - set(listed)
    foreign = sorted(unlisted | {d + "/" for d in folders - parents})
    if foreign:
        more = f" and {len(foreign) - 5} more" if len(foreign) > 5 else ""
        shown = ", ".join(foreign[:5]) + more
        raise OutputFolderError(
            f"output folder {where} holds {len(foreign)} file(s) that spd-eval did not write "
            f"({shown}); {remedy}"
        )
    return listed


def _remove_tool_files(path: Path, listed: Sequence[str]) -> list[str]:
    """Delete the listed files under ``path``, then the folders they leave empty.

    Returns what is left (files that appeared after the check), never deleted.
    """
    for name in listed:
        target = path / name
        if target.is_symlink() or target.is_file():
            target.unlink()
    for root, _, _ in sorted(os.walk(path, topdown=False), key=lambda w: -len(w[0])):
        try:
            os.rmdir(root)
        except OSError:
            pass
    return listed_files(path) if path.exists() else []


def check_output_folder(out: str | os.PathLike) -> Path:
    """Check that ``out`` can receive a run's output before any work starts.

    ``out`` may not exist yet (its missing parents are created), may be an
    empty folder, or a folder written by an earlier run, which the new run
    replaces: its :data:`MANIFEST` must list (``output_files``) every file
    in it, since only those are ever removed.

    Returns
    -------
    Path
        ``out``, absolute.

    Raises
    ------
    OutputFolderError
        If ``out`` is a file, a folder holding anything spd-eval did not
        write, or its parent folder cannot be created or written.
    """
    path = Path(out).expanduser().absolute()
    if path.is_symlink() or (path.exists() and not path.is_dir()):
        raise OutputFolderError(
            f"output folder {str(path)!r} is an existing file or link; choose another --out"
        )
    if path.exists() and os.path.ismount(path):
        raise OutputFolderError(
            f"output folder {str(path)!r} is a mount point: a run publishes its output by "
            "renaming the finished folder into place, which a mount point cannot be; choose "
            f"a folder inside it (--out {str(path / 'results')!r})"
        )
    if path.exists() and any(path.iterdir()):
        _tool_files(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        probe = tempfile.mkdtemp(prefix=f".{path.name}.check-", dir=path.parent)
    except OSError as exc:
        raise OutputFolderError(
            f"output folder {str(path)!r} cannot be written: {exc.strerror or exc}; "
            "choose a writable --out"
        ) from None
    os.rmdir(probe)
    return path


class _Lock:
    """An exclusive, non-blocking lock on ``.<name>.lock`` beside the output folder.

    ``fcntl.flock`` (POSIX): the kernel releases it when the process dies, so a
    killed run never blocks the next one. The file is removed on release; the
    inode check after locking makes that safe against a run that opened the
    file just before.
    """

    def __init__(self, out: Path) -> None:
        self.path = out.parent / f".{out.name}.lock"
        self.fd: int | None = None
        if fcntl is None:  # no flock (Windows): runs are not serialized
            return
        for _ in range(10):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise OutputFolderError(
                    f"output folder {str(out)!r} cannot be locked ({str(self.path)!r}: "
                    f"{exc.strerror or exc}); choose a writable --out"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = os.read(fd, 32).decode(errors="replace").strip()
                os.close(fd)
                raise OutputFolderError(
                    f"output folder {str(out)!r} is being written by another spd-eval run"
                    f"{f' (process {holder})' if holder else ''} (lock {str(self.path)!r}); "
                    "wait for it to finish or choose another --out"
                ) from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
                self.fd = fd
                return
            os.close(fd)  # the holder removed the file after we opened it: retry
        raise OutputFolderError(f"could not lock {str(self.path)!r}; try again")

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass
        os.close(self.fd)
        self.fd = None

    def __del__(self) -> None:
        # an OutputFolder dropped without being entered must not keep its folder locked
        self.release()


class OutputFolder:
    """Write into a hidden temporary sibling of ``out``; publish it on success.

    Use as a context manager; :attr:`path` is where to write. On a normal exit
    the temporary folder replaces ``out``: the files an earlier run wrote there
    (listed in its manifest, checked again just before) are removed, nothing
    else. On an exception, Ctrl-C or SIGTERM the temporary folder is deleted
    and ``out`` is left as it was. From construction to the end of the
    ``with`` block the folder is locked, so a second run into the same
    ``out`` fails at once with :class:`OutputFolderError`.
    """

    def __init__(self, out: str | os.PathLike) -> None:
        self.out = check_output_folder(out)
        self.path: Path | None = None
        self._lock = _Lock(self.out)
        self._previous_handler: Any = None
        try:
            check_output_folder(self.out)  # again, now that no other run can write it
        except BaseException:
            self._lock.release()
            raise

    def close(self) -> None:
        """Release the lock without writing (when the run is abandoned before ``with``)."""
        self._lock.release()

    def __enter__(self) -> Path:
        if threading.current_thread() is threading.main_thread():
            self._previous_handler = signal.signal(signal.SIGTERM, _raise_terminated)
        try:
            self.path = Path(
                tempfile.mkdtemp(prefix=f".{self.out.name}.partial-", dir=self.out.parent)
            )
        except BaseException:
            self._restore_handler()
            self._lock.release()
            raise
        return self.path

    def _restore_handler(self) -> None:
        if self._previous_handler is not None:
            signal.signal(signal.SIGTERM, self._previous_handler)
            self._previous_handler = None

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        assert self.path is not None
        # SIGTERM waits (blocked) until the folder is published or removed
        masked = hasattr(signal, "pthread_sigmask") and self._previous_handler is not None
        if masked:
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
        try:
            self._restore_handler()
            if exc_type is not None:
                shutil.rmtree(self.path, ignore_errors=True)
                return
            self._publish()
        finally:
            self._lock.release()
            if masked:
                signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})

    def _publish(self) -> None:
        assert self.path is not None
        listed: Sequence[str] = []
        if self.out.exists():
            try:
                listed = _tool_files(self.out) if any(self.out.iterdir()) else []
            except OutputFolderError as exc:
                kept = self.out.parent / f"{self.out.name}.unpublished-{_stamp()}"
                os.replace(self.path, kept)
                raise OutputFolderError(
                    f"{exc} (files were added during the run); this run's output is in "
                    f"{str(kept)!r}"
                ) from None
        old = None
        if self.out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.old-", dir=self.out.parent))
            os.replace(self.out, old / "previous")
        os.replace(self.path, self.out)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(self.out, 0o777 & ~mask)
        if old is not None:
            left = _remove_tool_files(old / "previous", listed)
            if left:
                kept = self.out.parent / f"{self.out.name}.unlisted-{_stamp()}"
                os.replace(old / "previous", kept)
                warnings.warn(
                    f"{len(left)} file(s) appeared in {str(self.out)!r} during the run and "
                    f"were not written by spd-eval; they were moved to {str(kept)!r}",
                    stacklevel=3,
                )
            os.rmdir(old)


def _raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated()


def _stamp() -> str:
    return _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
