"""Sweeps on a real Dask cluster: two worker processes, reached by the scheduler's address, give the local numbers.

The cluster is a ``distributed.LocalCluster`` with ``processes=True``: each worker is a process of its own
that rebuilds the sweep from its locator, builds (or loads) the loop's compiled library in its own right and
runs its chunks; the client only ships the draws and the integrator options. The cache folder is fresh, so
the two workers build the same library at the same time (the build writes every file under a name of its
own and renames it into place, so neither reads the other's half-written files).
"""

from __future__ import annotations

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")


@pytest.fixture
def cluster(tmp_path, monkeypatch):
    # The workers are spawned after this, so they inherit the fresh cache folder.
    monkeypatch.setenv("DYNAGEN_CACHE", str(tmp_path / "cache"))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  worker_dashboard_address=None) as c:
        yield c


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ballplate-afl-circle", "delta-ct-circle"])
def test_sweep_on_a_cluster_address_equals_the_local_engine(cluster, name):
    from dynagen.course.registry import sweep_spec
    from dynagen.sweep import run_sweep

    spec = sweep_spec(name)
    # Remote first: the two workers find the cache empty and build the library at the same time.
    remote = run_sweep(spec, 8, seed=4, chunk=3, engine="dask", address=cluster.scheduler_address, progress=False)
    local = run_sweep(spec, 8, seed=4, chunk=3, progress=False)
    assert remote.engine == "dask" and local.engine == "local"
    assert remote.options == local.options and remote.options["backend"] == "rodas"
    np.testing.assert_array_equal(remote.params, local.params)
    np.testing.assert_array_equal(remote.x0, local.x0)
    # The same C code runs each run whatever process or thread it lands on: the same numbers, bit for bit.
    np.testing.assert_array_equal(remote.values, local.values)
    np.testing.assert_array_equal(remote.converged, local.converged)
    assert remote.ok.all()
