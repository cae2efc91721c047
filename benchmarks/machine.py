"""What a benchmark says of the machine it ran on (the benchmarks import it as scripts do:
`from machine import cpu_model`)."""

from __future__ import annotations

import platform
from pathlib import Path


def cpu_model() -> str:
    """/proc/cpuinfo's model name, family, model and clock of the first CPU."""
    fields: dict[str, str] = {}
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        key, _, value = (part.strip() for part in line.partition(":"))
        fields.setdefault(key, value)
    return f"{fields.get('model name', platform.processor())} (family {fields.get('cpu family')}, model " \
           f"{fields.get('model')}, {fields.get('cpu MHz')} MHz)"
