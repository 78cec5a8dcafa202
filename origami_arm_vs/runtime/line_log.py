"""The launcher's output: every line of every child, ``[name] line``, on one log and in a file per child.

:class:`~origami_arm_vs.runtime.supervisor.Supervisor` hands each child's output pipe to
:meth:`LineLog.follow`, which reads it in a thread of its own. One lock serialises all writers,
so lines of different children never interleave mid-line; a closed or broken log never kills a
reader. Pure standard library.
"""

from __future__ import annotations

import os
import threading
from typing import Optional, TextIO


class LineLog:
    """Whole lines to ``log`` and, with ``log_dir``, to ``<log_dir>/<name>.log`` per child."""

    def __init__(self, log: TextIO, log_dir: Optional[str] = None):
        self.log = log
        self.log_dir = log_dir
        self._files: dict[str, TextIO] = {}
        self._lock = threading.Lock()

    def open(self, name: str) -> None:
        """Open (append) the file of child ``name``, once, when there is a log directory."""
        if self.log_dir and name not in self._files:
            os.makedirs(self.log_dir, exist_ok=True)
            self._files[name] = open(os.path.join(self.log_dir, f"{name}.log"), "a", encoding="utf-8")

    def write(self, name: Optional[str], line: str) -> None:
        """Write ``line`` (ending in a newline) to the log and, for a child (``name``), to its file."""
        with self._lock:
            try:
                self.log.write(line)
                self.log.flush()
            except (OSError, ValueError):  # a closed or broken log must not kill a reader
                pass
            logfile = self._files.get(name) if name is not None else None
            if logfile is not None:
                try:
                    logfile.write(line)
                    logfile.flush()
                except (OSError, ValueError):
                    pass

    def follow(self, name: str, stream) -> threading.Thread:
        """Start a daemon thread that writes every line of the byte ``stream`` as ``[name] line``
        until it ends, then closes it."""
        reader = threading.Thread(target=self._read, args=(name, stream), name=f"reader-{name}", daemon=True)
        reader.start()
        return reader

    def _read(self, name: str, stream) -> None:
        prefix = f"[{name}] "
        try:
            for raw in iter(stream.readline, b""):
                text = raw.decode("utf-8", errors="replace").rstrip("\r\n")
                self.write(name, prefix + text + "\n")
        except (OSError, ValueError):
            pass
        finally:
            try:
                stream.close()
            except OSError:
                pass

    def close(self) -> None:
        """Close the per-child files (the log itself belongs to the caller)."""
        with self._lock:
            for f in self._files.values():
                f.close()
            self._files.clear()
