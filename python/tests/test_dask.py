import pytest

import plantscan

pytest.importorskip("distributed")
pd = pytest.importorskip("pandas")


def test_measure_many_local_cluster(plant_files, tmp_path, untimed):
    from distributed import Client, LocalCluster

    bad = tmp_path / "broken.ply"
    bad.write_text("ply\nformat nonsense\n")
    paths = [plant_files["maize"], bad, plant_files["tomato"], plant_files["chilli"]]
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        # area=False: leaf areas (the slowest stage) are tested in test_api;
        # here they only show that options reach the workers.
        df = plantscan.dask.measure_many(paths, client=client, units="cm", area=False)
    assert isinstance(df, pd.DataFrame)
    assert list(df["path"]) == [str(p) for p in paths]
    assert list(df["status"]) == ["ok", "failed", "ok", "ok"]
    assert "broken.ply" in df.loc[1, "error"] and "InputError" in df.loc[1, "error"]
    for i in (0, 2, 3):
        want = plantscan.measure_file(paths[i], units="cm", area=False)
        assert untimed(df.loc[i, "traits"]) == untimed(want)
        assert df.loc[i, "leaf_count"] == want["plant"]["leaf_count"]
        d = want["plant"]["stem_diameter"]
        assert pd.isna(df.loc[i, "stem_diameter"]) if d is None else df.loc[i, "stem_diameter"] == d
        assert df.loc[i, "units"] == "cm"
        assert df.loc[i, "leaf_area"] is None or pd.isna(df.loc[i, "leaf_area"])


def test_measure_many_default_cluster(plant_files):
    df = plantscan.dask.measure_many([plant_files["chilli"]], n_workers=1)
    assert list(df["status"]) == ["ok"]
    assert df.loc[0, "leaf_area"] == df.loc[0, "traits"]["plant"]["leaf_area"] > 0
