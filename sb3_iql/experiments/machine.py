"""What machine a benchmark or experiment ran on (for the docs' "command, machine, date")."""

from __future__ import annotations

import os
import platform
import time


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (or the platform's processor string)."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_summary() -> str:
    """``"<cpu> · <n> cores · Python x.y.z · YYYY-MM-DD HH:MM"``."""
    stamp = time.strftime("%Y-%m-%d %H:%M")
    return f"{cpu_model()} · {os.cpu_count()} cores · Python {platform.python_version()} · {stamp}"
