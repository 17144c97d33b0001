"""Checkpoints: a run's state written atomically, refused when it belongs to another run.

A checkpoint is ONE ``.npz`` file per method in the checkpoint folder (``DIR/pi.ckpt.npz``,
``DIR/mcs.ckpt.npz``): numpy arrays plus a JSON header and JSON metadata. It is written to a
temporary file in the same folder, flushed, fsync'ed, renamed over the old one (``os.replace``
is atomic on POSIX) and the folder is fsync'ed, so at any instant the folder holds either the
previous complete checkpoint or the new complete one, never a torn file - a full disk or a
SIGKILL mid-write leaves the previous checkpoint intact.

The header records the format version, the gearpi version, the method and the SHA-256 of the
method and the full TOML config; :meth:`Checkpointer.load` refuses, with one line, a checkpoint
whose header differs from the current run's (another config, method, version or format).

:class:`Checkpointer` is also the run's control: engines call ``after_step(state_fn, n)`` after
each step (PI) or merged batch of chunks (MCS); it saves when due (every N steps/chunks or every
S seconds, :class:`Every`) or when a signal asked the run to stop, then raises
:class:`Interrupted`. Engines know nothing of files: ``state_fn()`` returns ``(arrays, meta)``.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import re
import signal
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__
from .errors import CheckpointError, CheckpointRefused, Interrupted

_UMASK = os.umask(0o022)  # read the process umask (the only way) and put it back
os.umask(_UMASK)
#: bump when the layout of a checkpoint changes (old checkpoints are then refused)
FORMAT_VERSION = 1
_HEADER = "__header__"
_META = "__meta__"


def config_hash(config_toml: str, method: str) -> str:
    """SHA-256 (hex) of the method and the full TOML config: the identity of a run."""
    return hashlib.sha256(f"{method}\n{config_toml}".encode()).hexdigest()


def header_for(config_toml: str, method: str) -> dict:
    return {"format": FORMAT_VERSION, "gearpi_version": __version__, "method": method,
            "config_hash": config_hash(config_toml, method)}


def _fsync_dir(folder: Path) -> None:
    """fsync a folder so a rename in it survives a crash (no-op where unsupported)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path``: temporary file in the same folder, fsync, rename, fsync of
    the folder. On any failure the temporary file is removed and ``path`` is untouched."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o666 & ~_UMASK)  # not mkstemp's 0600: results are shared
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def save_npz(path: Path, header: dict, arrays: dict[str, np.ndarray], meta: dict) -> None:
    """Serialise to memory (``np.savez``, no pickle), then :func:`write_atomic`."""
    buf = io.BytesIO()
    np.savez(buf, **{_HEADER: np.array(json.dumps(header)), _META: np.array(json.dumps(meta))},
             **{k: np.asarray(v) for k, v in arrays.items()})
    write_atomic(path, buf.getvalue())


def load_npz(path: Path) -> tuple[dict, dict[str, np.ndarray], dict]:
    """``(header, arrays, meta)`` of a checkpoint file; :class:`CheckpointError` if damaged."""
    try:
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(str(z[_HEADER]))
            meta = json.loads(str(z[_META]))
            arrays = {k: z[k] for k in z.files if k not in (_HEADER, _META)}
    except Exception as err:  # zipfile/numpy/json raise many types for damaged files
        msg = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise CheckpointRefused(f"checkpoint error: {path}: not a readable gearpi checkpoint "
                              f"({msg}); remove it to start afresh") from None
    return header, arrays, meta


def check_header(path: Path, found: dict, wanted: dict) -> None:
    """Refuse (one line) a checkpoint whose header is not the current run's."""
    for key, what in (("format", "checkpoint format"), ("gearpi_version", "gearpi version"),
                      ("method", "method"), ("config_hash", "config")):
        if found.get(key) != wanted[key]:
            shown = (lambda v: str(v)[:12]) if key == "config_hash" else repr
            raise CheckpointRefused(
                f"checkpoint error: {path} was written for another {what} "
                f"({key} {shown(found.get(key))}, this run {shown(wanted[key])}); "
                "run with the same config and gearpi version, or remove the checkpoint")


@dataclass(frozen=True)
class Every:
    """When to checkpoint: every ``steps`` steps (PI) / chunks (MCS), or every ``seconds``."""

    steps: int | None = None
    seconds: float | None = None

    @classmethod
    def parse(cls, text: str) -> Every:
        """``"100"`` (steps or chunks), ``"30s"``, ``"5m"``; ValueError with a one-line
        message naming what is allowed."""
        m = re.fullmatch(r"\s*(\d+(?:\.\d*)?)\s*([sm]?)\s*", str(text))
        if m is None or float(m.group(1)) <= 0 or (not m.group(2) and "." in m.group(1)):
            raise ValueError(f"--checkpoint-every = {text!r}: allowed: a positive integer "
                             "(steps for PI, chunks for MCS) or seconds like '30s', '5m'")
        if not m.group(2):
            return cls(steps=int(m.group(1)))
        return cls(seconds=float(m.group(1)) * (60.0 if m.group(2) == "m" else 1.0))


#: default: every 60 s - at most a minute of work lost; a save of the default PI grid (121 x
#: 81 x 31 doubles + history, 2.5 MB) took 27-136 ms (BENCHMARKS, loaded machine): < 0.3 %
DEFAULT_EVERY = Every(seconds=60.0)


class Checkpointer:
    """Checkpoint control of one run (``folder=None``: only the stop-on-signal part).

    ``after_step(state_fn, n=1)``: count ``n`` steps/chunks; save ``state_fn()`` when due or
    when a signal arrived; in the latter case raise :class:`Interrupted`. ``load()``: the
    saved ``(arrays, meta)`` of this run, or None when there is none to resume.
    """

    def __init__(self, folder: Path | None, config_toml: str, method: str,
                 every: Every = DEFAULT_EVERY, resume: bool = False,
                 clock: Callable[[], float] = time.monotonic):
        self.folder = None if folder is None else Path(folder)
        self.method = method
        self.header = header_for(config_toml, method)
        self.every, self.resume, self.clock = every, resume, clock
        self.stop_signal: int | None = None
        self.saves = 0
        #: per-step check of the engine's statistics (gearpi.guards.StepGuard); an error it
        #: raises with ``resumable = True`` is preceded by a checkpoint
        self.guard: Callable[[dict], None] | None = None
        self._count = 0
        self._last = clock()

    @property
    def path(self) -> Path | None:
        return None if self.folder is None else self.folder / f"{self.method}.ckpt.npz"

    def exists(self) -> bool:
        return self.path is not None and self.path.is_file()

    def load(self) -> tuple[dict[str, np.ndarray], dict] | None:
        if not (self.resume and self.exists()):
            return None
        header, arrays, meta = load_npz(self.path)
        check_header(self.path, header, self.header)
        return arrays, meta

    def save(self, arrays: dict[str, np.ndarray], meta: dict) -> Path:
        assert self.path is not None
        try:
            save_npz(self.path, self.header, arrays, meta)
        except OSError as err:
            raise CheckpointError(f"checkpoint error: cannot write {self.path}: "
                                  f"{err.strerror or err} (the previous checkpoint, if any, "
                                  "is intact)") from None
        self.saves += 1
        self._count, self._last = 0, self.clock()
        return self.path

    def due(self) -> bool:
        e = self.every
        return ((e.steps is not None and self._count >= e.steps)
                or (e.seconds is not None and self.clock() - self._last >= e.seconds))

    def after_step(self, state_fn: Callable[[], tuple[dict, dict]], n: int = 1,
                   stats: dict | None = None) -> None:
        self._count += n
        if self.guard is not None and stats is not None:
            try:
                self.guard(stats)
            except Exception as err:
                if getattr(err, "resumable", False) and self.folder is not None:
                    self.save(*state_fn())
                raise
        stop = self.stop_signal
        if self.folder is not None and (stop is not None or self.due()):
            self.save(*state_fn())
        if stop is not None:
            raise Interrupted(stop, self.path if self.folder is not None else None)

    def remove(self) -> None:
        """Delete the checkpoint (after the result file is safely written)."""
        if self.path is not None:
            self.path.unlink(missing_ok=True)

    @contextlib.contextmanager
    def signals(self):
        """While inside: SIGINT and SIGTERM only set ``stop_signal`` (the engine stops at the
        next step boundary, after saving); the previous handlers come back on exit."""
        def handler(signum, _frame):
            self.stop_signal = signum

        if threading.current_thread() is not threading.main_thread():
            yield self  # Python delivers signals to the main thread only: nothing to install
            return
        old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield self
        finally:
            for s, h in old.items():
                signal.signal(s, h)
