# SPDX-License-Identifier: GPL-3.0-or-later
import pathlib
import sys

# Test helpers live in tests/dmtest.py; --import-mode=importlib keeps sys.path
# alone, so put this folder on it once.
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
