"""Make the recording tests' support module (record_samples) importable under --import-mode=importlib."""

from pathlib import Path
import sys

_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)
