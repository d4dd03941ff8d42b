import h5py
import numpy as np
import pytest

from mood_cli.core.errors import MoodError
from mood_cli.data.datasets import TransitionData, load_dataset, save_dataset
from mood_cli.stages.split import SplitConfig, run_split


def test_collected_file_has_d4rl_keys_and_provenance(ip_data):
    with h5py.File(ip_data) as f:
        for k in ("observations", "actions", "rewards", "next_observations", "terminals", "timeouts",
                  "episode_index", "episode_return", "step_index"):
            assert k in f
        assert f["observations"].dtype == np.float32
        assert f.attrs["env_id"] == "InvertedPendulum-v5"
        assert "gymnasium" in f.attrs["versions"] and "mujoco" in f.attrs["versions"]
    d = load_dataset(ip_data)
    assert d.episode_index[0] == 0 and d.episode_index[-1] == 119
    # every episode ends in exactly one terminal or timeout, and next_obs chains to obs
    ends = d.terminals | d.timeouts
    assert ends.sum() == 120
    same_ep = d.episode_index[1:] == d.episode_index[:-1]
    assert np.allclose(d.next_observations[:-1][same_ep], d.observations[1:][same_ep])
    # the recorded episode return is the sum of that episode's rewards
    sums = np.bincount(d.episode_index, weights=d.rewards)
    assert np.allclose(sums[d.episode_index], d.episode_return, atol=1e-4)
    assert (d.step_index == 0).sum() == 120


def test_round_trip_is_exact(ip_data, tmp_path):
    d = load_dataset(ip_data)
    save_dataset(d, tmp_path / "copy.h5")
    e = load_dataset(tmp_path / "copy.h5")
    for k in ("observations", "actions", "rewards", "next_observations", "episode_index", "step_index"):
        assert np.array_equal(getattr(d, k), getattr(e, k))
    assert e.attrs["env_id"] == d.attrs["env_id"]


def test_written_files_follow_the_umask_not_the_temporary_files_0600(ip_data, tmp_path):
    import os
    d = load_dataset(ip_data)
    old = os.umask(0o022)
    try:
        save_dataset(d, tmp_path / "shared.h5")
        os.umask(0o077)
        save_dataset(d, tmp_path / "private.h5")
    finally:
        os.umask(old)
    assert (tmp_path / "shared.h5").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "private.h5").stat().st_mode & 0o777 == 0o600
    assert not list(tmp_path.glob(".*.tmp"))


def test_d4rl_file_without_episode_columns(tmp_path):
    p = tmp_path / "d4rl.h5"
    n = 10
    with h5py.File(p, "w") as f:
        f["observations"] = np.random.randn(n, 3)
        f["actions"] = np.random.randn(n, 1)
        f["rewards"] = np.ones(n)
        f["next_observations"] = np.random.randn(n, 3)
        f["terminals"] = np.array([0, 0, 1, 0, 0, 0, 0, 1, 0, 0], dtype=bool)
        f["timeouts"] = np.zeros(n, dtype=bool)
    d = load_dataset(p)
    assert d.episode_index.tolist() == [0, 0, 0, 1, 1, 1, 1, 1, 2, 2]
    assert d.step_index.tolist() == [0, 1, 2, 0, 1, 2, 3, 4, 0, 1]
    assert d.episode_returns().tolist() == [3, 5, 2]


@pytest.mark.parametrize("mutate, message", [
    (lambda f: f.__delitem__("actions"), "lacks the key"),
    (lambda f: (f.__delitem__("rewards"), f.create_dataset("rewards", data=np.ones(3))), "has 3 rows"),
    (lambda f: f["observations"].__setitem__((2, 1), np.nan), "NaN or inf"),
    (lambda f: f["rewards"].__setitem__(4, np.inf), "NaN or inf"),
    (lambda f: (f.__delitem__("next_observations"),
                f.create_dataset("next_observations", data=np.zeros((10, 2)))), "shape"),
])
def test_bad_files_give_one_clear_error(ip_data, tmp_path, mutate, message):
    p = tmp_path / "bad.h5"
    save_dataset(load_dataset(ip_data).select(np.arange(10)), p)
    with h5py.File(p, "a") as f:
        mutate(f)
    with pytest.raises(MoodError, match=message):
        load_dataset(p)


def test_corrupt_and_truncated_files(ip_data, tmp_path):
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not an hdf5 file at all" * 10)
    with pytest.raises(MoodError, match="not a readable HDF5"):
        load_dataset(junk)
    cut = tmp_path / "cut.h5"
    cut.write_bytes(ip_data.read_bytes()[:5000])
    with pytest.raises(MoodError):
        load_dataset(cut)


def test_split_by_episodes_is_deterministic_and_records_parent(ip_data, tmp_path):
    a = run_split(SplitConfig(str(ip_data), str(tmp_path / "a.h5"), episodes="10:50", max_rows=100, seed=3))
    b = run_split(SplitConfig(str(ip_data), str(tmp_path / "b.h5"), episodes="10:50", max_rows=100, seed=3))
    assert a.transitions == 100
    da, db = load_dataset(a.output), load_dataset(b.output)
    assert np.array_equal(da.observations, db.observations)
    assert da.episode_index.min() >= 10 and da.episode_index.max() < 50
    assert "sha256" in da.attrs["provenance"] and "[10, 50]" in da.attrs["provenance"].replace("\n", "")


def test_quality_splits_are_the_papers_episode_ranges_sized_like_the_low_set(tmp_path):
    lengths = np.where(np.arange(3000) < 2000, 2, 5)  # the medium episodes are longer, as a learning agent's are
    ep = np.repeat(np.arange(3000), lengths)
    n = len(ep)
    obs = np.arange(n, dtype=np.float32)[:, None].repeat(4, 1)
    data = TransitionData(obs, np.zeros((n, 1), np.float32), np.zeros(n, np.float32), obs + 1, np.zeros(n, bool),
                          np.zeros(n, bool), ep, ep.astype(np.float32), np.zeros(n, np.int64),
                          attrs={"env_id": "InvertedPendulum-v5"})
    save_dataset(data, tmp_path / "data.h5")

    def split(quality, max_rows=None):
        out = tmp_path / f"{quality}-{max_rows}.h5"
        return run_split(SplitConfig(str(tmp_path / "data.h5"), str(out), quality=quality, max_rows=max_rows))

    low, medium = split("low"), split("medium")
    assert low.transitions == medium.transitions == 4000 and low.episodes == 2000
    assert load_dataset(medium.output).episode_index.min() >= 2000
    assert split("low", 1000).transitions == split("medium", 1000).transitions == 1000
    assert split("medium", 10**6).transitions == 4000  # --max-rows above the low set's size: still the low size


def test_split_out_of_range_is_refused(ip_data, tmp_path):
    with pytest.raises(MoodError, match="has only 120 episodes"):
        run_split(SplitConfig(str(ip_data), str(tmp_path / "x.h5"), episodes="100:200"))
    with pytest.raises(MoodError, match="selects nothing"):
        run_split(SplitConfig(str(ip_data), str(tmp_path / "x.h5"), quality="medium"))
    assert not (tmp_path / "x.h5").exists()
