"""What every benchmark script writes: its report as JSON (to a file and stdout) with the machine it ran on."""

import json
import os
import platform
from pathlib import Path

import torch


def machine_info() -> dict:
    return {"cpu_count": os.cpu_count(), "torch_threads": torch.get_num_threads(), "platform": platform.platform(),
            "python": platform.python_version(), "torch": torch.__version__}


def write_report(path: Path, report: dict) -> None:
    """Add the machine to ``report``, write it to ``path`` and print it."""
    report = {**report, "machine": machine_info()}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))  # noqa: T201
