import numpy as np

from dpkit.data.windows import split_episodes, window_indices


def test_windows_pad_by_repetition_and_stay_in_episode():
    ends = np.array([5, 12])                    # episodes [0,5) and [5,12)
    idx = window_indices(ends, horizon=4, pad_before=1, pad_after=2)
    # episode 0: starts -1..(5-4+2)=3 -> 5 windows; episode 1 (length 7): -1..5 -> 7 windows
    assert idx.shape == (12, 4)
    assert idx[0].tolist() == [0, 0, 1, 2]      # first step repeated once (pad before)
    assert idx[4].tolist() == [3, 4, 4, 4]      # last step repeated (pad after)
    for row in idx[:5]:
        assert row.max() < 5                    # never crosses into episode 1
    for row in idx[5:]:
        assert row.min() >= 5
    assert idx[5].tolist() == [5, 5, 6, 7]


def test_standard_horizons_cover_every_step():
    ends = np.array([30])
    idx = window_indices(ends, horizon=16, pad_before=1, pad_after=7)
    assert idx.shape == (30 - 16 + 7 + 1 + 1, 16)
    obs_rows = idx[:, :2]
    assert set(obs_rows[:, 1].tolist()) == set(range(0, 23))   # every obs step appears


def test_short_episode_gives_one_window():
    idx = window_indices(np.array([3]), horizon=16, pad_before=1, pad_after=7)
    assert len(idx) >= 1 and idx.max() == 2


def test_split_is_seeded_and_disjoint():
    tr, va = split_episodes(20, 0.1, seed=1)
    tr2, va2 = split_episodes(20, 0.1, seed=1)
    assert np.array_equal(tr, tr2) and np.array_equal(va, va2)
    assert len(va) == 2 and not set(tr) & set(va) and len(tr) + len(va) == 20
