"""Describe the machine a benchmark ran on (printed with every benchmark's figures)."""

from __future__ import annotations

import os
import platform

import numpy as np

__all__ = ["machine_description"]


def machine_description() -> str:
    """One line: CPU model, core count, OS, Python and numpy versions."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as info:
            for line in info:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (
        f"{cpu}; {os.cpu_count()} cores; {platform.system()} {platform.release()}; "
        f"Python {platform.python_version()}; numpy {np.__version__}"
    )
