import logging

import pytest


@pytest.fixture(scope="session")
def dask_client():
    """A Client of a LocalCluster of two single-threaded worker processes (the `dask` extra)."""
    distributed = pytest.importorskip("dask.distributed")
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.WARNING,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        yield client
