"""``--cluster``: the TO stage's trajectory groups on a real Dask cluster (scheduler and worker processes on
loopback) give the same library, byte for byte, as the local process pool."""

from flows.dask_loopback import loopback_cluster
from storage import list_artifacts, open_store, verify_artifact


def test_the_to_stage_on_a_dask_cluster_writes_what_the_local_pool_writes(prefect_api, tmp_path):
    from flows.to_generation import ToGenerationParams, to_generation

    local = to_generation(ToGenerationParams(preset="smoke", skills=["box_pickup"], store=str(tmp_path / "local")))
    with loopback_cluster(workers=1) as cluster:
        store = str(tmp_path / "dask")
        ref = to_generation(ToGenerationParams(preset="smoke", skills=["box_pickup"], store=store,
                                               cluster=cluster.address))["box_pickup"]
    assert ref.digest == local["box_pickup"].digest
    assert verify_artifact(open_store(store), "to_generation", ref.digest) == []
    [on_dask] = list_artifacts(open_store(store), "to_generation")
    [on_pool] = list_artifacts(open_store(str(tmp_path / "local")), "to_generation")
    assert on_dask["files"].keys() == on_pool["files"].keys()
    # the same trajectories to the byte (the stats and the summary also hold the solve times, which differ)
    assert on_dask["files"]["library.parquet"] == on_pool["files"]["library.parquet"]
