"""What the service benches measure of the processes they start: a free loopback port, CPU seconds.

Server CPU per request is read from ``/proc`` (user + system time of the server's
processes), so a busy machine stretches the wall clock but not the figure.
"""

from __future__ import annotations

import os
import socket
from pathlib import Path


def free_port() -> int:
    """A loopback port free at the time of asking."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cpu_s(*pids: int) -> float:
    """User + system CPU seconds the processes ``pids`` have used so far (Linux)."""
    total = 0.0
    for pid in pids:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total
