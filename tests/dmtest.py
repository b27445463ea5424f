# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared test helpers: where the repository and the shared data are, and
meshes the project makes itself."""

import os
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parent.parent
SHARED_DATA = pathlib.Path(os.environ.get("DMORPH_SHARED_DATA", REPO.parent / "shared" / "data"))


def shared_data(*parts):
    """Path inside ../shared/data, or skip the test saying why it cannot run."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared research data not present at {path} "
                    "(the meshes are not redistributable, so they are not in the repository)")
    return path
