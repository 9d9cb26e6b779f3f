"""``--cluster``: the TO stage's trajectory groups on a real Dask cluster (scheduler and worker processes on
loopback) give the same library, byte for byte, as the local process pool."""

from flows.dask_loopback import loopback_cluster
from storage import list_artifacts, open_store, verify_artifact


def test_the_to_stage_on_a_dask_cluster_writes_what_the_local_pool_writes(prefect_api, tmp_path):
    from flows.to_generation import to_generation

    local = to_generation(preset="smoke", skills=["box_pickup"], store=str(tmp_path / "local"))
    with loopback_cluster(workers=1) as cluster:
        store = str(tmp_path / "dask")
        ref = to_generation(preset="smoke", skills=["box_pickup"], store=store, cluster=cluster.address)["box_pickup"]
    assert ref.digest == local["box_pickup"].digest
    assert verify_artifact(open_store(store), "to_generation", ref.digest) == []
    [on_dask] = list_artifacts(open_store(store), "to_generation")
    [on_pool] = list_artifacts(open_store(str(tmp_path / "local")), "to_generation")
    assert on_dask["files"].keys() == on_pool["files"].keys()
    # the same trajectories to the byte (the stats and the summary also hold the solve times, which differ)
    assert on_dask["files"]["library.parquet"] == on_pool["files"]["library.parquet"]


def test_a_worker_killed_mid_task_loses_nothing(prefect_api, tmp_path):
    """Dask gives the task of a killed worker to another one: the stage completes with complete artifacts."""
    import os
    import signal
    import threading
    import time

    from distributed import Client

    from flows.to_generation import to_generation

    store = str(tmp_path / "store")
    with loopback_cluster(workers=2) as cluster, Client(cluster.address) as client:
        victims: list[int] = []

        def kill_the_first_busy_worker() -> None:
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                busy = [address for address, keys in client.processing().items() if keys]
                if busy:
                    pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
                    time.sleep(0.5)  # the task is under way
                    os.killpg(os.getpgid(pid), signal.SIGKILL)
                    victims.append(pid)
                    return
                time.sleep(0.05)

        killer = threading.Thread(target=kill_the_first_busy_worker)
        killer.start()
        refs = to_generation(preset="smoke", skills=["wipe", "box_pickup"], store=store, cluster=cluster.address)
        killer.join()
    assert victims, "no worker was busy: nothing was killed"
    opened = open_store(store)
    assert sorted(m["summary"]["skill"] for m in list_artifacts(opened, "to_generation")) == ["box_pickup", "wipe"]
    for ref in refs.values():
        assert ref.summary["valid"] == 2 and verify_artifact(opened, "to_generation", ref.digest) == []
