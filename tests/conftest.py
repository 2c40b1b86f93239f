"""Every test's remembered vet verdicts (``ccs_viz.reading.rrd_vet``) in a folder of the session's own,
never the user's ~/.cache."""

import os

import pytest


@pytest.fixture(autouse=True, scope="session")
def _own_cache_dir(tmp_path_factory: pytest.TempPathFactory) -> None:
    os.environ["CCS_VIZ_CACHE_DIR"] = str(tmp_path_factory.mktemp("ccs-viz-cache"))
