"""Whether the embedded cluster's postmaster is alive, read from ``postmaster.pid`` and ``/proc``."""

from __future__ import annotations

import os
import time
from pathlib import Path


def _proc_stat(pid: int) -> tuple[str, str, int] | None:
    """(command name, state letter, parent pid) of a process, None if there is none."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    name_end = stat.rindex(")")
    state, parent = stat[name_end + 2 :].split()[:2]
    return stat[stat.index("(") + 1 : name_end], state, int(parent)


def _postmaster_pid(cluster: Path) -> int | None:
    try:
        return int((cluster / "postmaster.pid").read_text().split()[0])
    except (OSError, IndexError, ValueError):
        return None


def is_running(cluster: Path) -> bool:
    """Whether the postmaster of ``cluster/postmaster.pid`` is a live postgres process.

    ``pg_ctl status`` only asks whether the pid exists, which is also true of a zombie (a container whose
    init does not reap) and of an unrelated process that got the pid after a reboot.
    """
    pid = _postmaster_pid(cluster)
    stat = None if pid is None else _proc_stat(pid)
    return stat is not None and stat[1] != "Z" and stat[0].startswith("postgres")


def clear_stale_pid(cluster: Path, timeout_s: float) -> None:
    """Remove a ``postmaster.pid`` whose pid is a zombie or another program (the server refuses to start).

    A vanished pid is left to the server, which then also checks that no orphaned backend still uses the
    old shared memory. Orphans of a zombie postmaster are still its children: wait up to ``timeout_s`` for
    them to exit.
    """
    pid = _postmaster_pid(cluster)
    if pid is None or _proc_stat(pid) is None:
        return
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and any(
        stat is not None and stat[2] == pid
        for stat in (_proc_stat(int(entry)) for entry in os.listdir("/proc") if entry.isdigit())
    ):
        time.sleep(0.1)
    (cluster / "postmaster.pid").unlink(missing_ok=True)
