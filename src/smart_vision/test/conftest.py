"""Test helpers of smart_vision: the synthetic scene renderer lives next to the tests."""

from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent))
