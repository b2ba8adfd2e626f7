"""The `grasplab` binary the training tests drive: env GRASPLAB_BIN, default ../target/debug/grasplab.

One place for its path and for running it, so every test module finds the same binary the same way.
"""

import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("GRASPLAB_BIN", ROOT / "target" / "debug" / "grasplab"))


def run(*args) -> None:
    """Run `grasplab ARGS…`, failing the test with its output if it exits non-zero."""
    subprocess.run([str(BIN), *map(str, args)], check=True, capture_output=True)
