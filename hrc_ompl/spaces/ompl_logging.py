"""Route OMPL's console messages into Python :mod:`logging` (quiet by default).

The ``ompl`` 2.0 wheel cannot take a Python :class:`ompl.util.OutputHandler`
subclass (it has no bound constructor), so the bridge installs OMPL's own
:class:`ompl.util.OutputHandlerFile` on an *unlinked* temporary file and
reads it back: every :func:`pump` turns the new lines into records of the
``ompl`` logger (``Error`` → ERROR, ``Warning`` → WARNING, ``Info`` → INFO,
``Debug`` → DEBUG); a message already forwarded once is repeated at DEBUG
only (a benchmark would otherwise print the same BIT* warning per run).
OMPL's own level is set to ``LOG_WARN`` so nothing chatty is formatted in
C++ at all.

:func:`install` runs on the first import of :mod:`hrc_ompl.spaces` (and so of
every hrc-ompl OMPL module). The package pumps after its own planner calls;
call :func:`pump` yourself after calling OMPL's planners directly, or
:func:`uninstall` to give the console back to OMPL.

At interpreter exit the handler is released before nanobind's leak check
runs, so the bridge itself never adds a "nanobind: leaked ..." line.
"""

from __future__ import annotations

import atexit
import logging
import os
import tempfile
import threading

__all__ = [
    "install",
    "is_installed",
    "pump",
    "set_ompl_level",
    "silence_exit_leak_report",
    "uninstall",
]

logger = logging.getLogger("ompl")

_LEVELS = {
    "Error:": logging.ERROR,
    "Warning:": logging.WARNING,
    "Info:": logging.INFO,
    "Debug:": logging.DEBUG,
}

_lock = threading.Lock()
_state: dict = {"handler": None, "reader": None, "buffer": ""}
#: messages already forwarded once; repeats go out at DEBUG level
_seen: set[str] = set()


def _ompl_util():
    from ompl import util as ou

    return ou


def set_ompl_level(level: int) -> None:
    """Set OMPL's C++ log level from a Python :mod:`logging` level (e.g. ``logging.INFO``)."""
    ou = _ompl_util()
    if level <= logging.DEBUG:
        ou.setLogLevel(ou.LOG_DEBUG)
    elif level <= logging.INFO:
        ou.setLogLevel(ou.LOG_INFO)
    elif level <= logging.WARNING:
        ou.setLogLevel(ou.LOG_WARN)
    elif level <= logging.ERROR:
        ou.setLogLevel(ou.LOG_ERROR)
    else:
        ou.setLogLevel(ou.LOG_NONE)


def is_installed() -> bool:
    """Whether OMPL's output currently goes to Python logging."""
    return _state["handler"] is not None


def install(level: int = logging.WARNING) -> None:
    """Send OMPL's console output to the ``ompl`` Python logger (idempotent).

    Parameters
    ----------
    level : int
        Python logging level that OMPL itself should emit at (default
        WARNING: OMPL's ``Info:`` lines are not even produced).
    """
    with _lock:
        if _state["handler"] is None:
            ou = _ompl_util()
            fd, path = tempfile.mkstemp(prefix="hrc_ompl_ompl_", suffix=".log")
            try:
                handler = ou.OutputHandlerFile(path)
                reader = open(path, encoding="utf-8", errors="replace")  # noqa: SIM115
            finally:
                os.close(fd)
                os.unlink(path)  # both ends keep the inode; nothing is left in /tmp
            ou.useOutputHandler(handler)
            _state.update(handler=handler, reader=reader, buffer="")
        set_ompl_level(level)


def pump() -> int:
    """Forward OMPL messages written since the last call to Python logging.

    Returns
    -------
    int
        The number of messages forwarded.
    """
    with _lock:
        reader = _state["reader"]
        if reader is None:
            return 0
        text = _state["buffer"] + reader.read()
        if not text:
            return 0
        # keep an unterminated last line for the next pump
        cut = text.rfind("\n") + 1
        _state["buffer"] = text[cut:]
        lines = text[:cut].splitlines()
    return _emit(lines)


def _emit(lines: list[str]) -> int:
    n = 0
    level, body, where = None, [], ""

    def flush():
        nonlocal n
        if level is not None:
            msg = "\n".join(body).strip()
            if where:
                msg = f"{msg} ({where.strip()})"
            lvl = level if msg not in _seen else logging.DEBUG
            _seen.add(msg)
            logger.log(lvl, "%s", msg)
            n += 1

    for line in lines:
        head = line.split(" ", 1)[0]
        if head in _LEVELS:
            flush()
            level, body, where = _LEVELS[head], [line[len(head) :].strip()], ""
        elif line.startswith("         at line"):
            where = line
        elif level is not None:
            body.append(line)
    flush()
    return n


def uninstall() -> None:
    """Give OMPL's console back to it (messages go to stdout/stderr again)."""
    pump()
    with _lock:
        if _state["handler"] is None:
            return
        ou = _ompl_util()
        ou.restorePreviousOutputHandler()
        _state["reader"].close()
        _state.update(handler=None, reader=None, buffer="")


def _at_exit() -> None:
    # Flush what is left, then drop the handler (a live nanobind instance at
    # exit would be reported as a leak). OMPL gets no handler, so nothing it
    # prints during finalisation can touch freed memory.
    try:
        pump()
        with _lock:
            if _state["handler"] is not None:
                _ompl_util().noOutputHandler()
                _state["reader"].close()
                _state.update(handler=None, reader=None, buffer="")
    except Exception:  # pragma: no cover - interpreter teardown
        pass


atexit.register(_at_exit)

_silenced = False


def silence_exit_leak_report() -> None:
    """Drop nanobind's "leaked instances" report printed after the interpreter exits.

    For objects that OMPL itself keeps alive, which no Python code can free:
    measured, ``BITstar.getPlannerData`` (called by ``ompl.tools.Benchmark``
    after every run) leaves its SpaceInformation — and the Python validity
    checker and state space it holds — alive until exit, and nanobind then
    reports them on stderr. This registers an exit hook that points file
    descriptor 2 at ``/dev/null`` once Python's own exit handlers are done, so
    only that report is lost. ``hrc-ompl bench planners`` calls it when it
    runs BITstar; library code never does.
    """
    global _silenced
    if _silenced:
        return
    _silenced = True

    def hook() -> None:
        try:
            import sys

            _at_exit()  # forward OMPL's last messages first
            logging.shutdown()
            sys.stderr.flush()
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, 2)
        except Exception:  # pragma: no cover - interpreter teardown
            pass

    # atexit runs the last-registered handler first, so stderr output of
    # handlers registered before this call is lost too (there is none in the CLI)
    atexit.register(hook)
