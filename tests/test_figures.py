"""dpkit.figures.save_figure: the one way dpkit writes a figure."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

from dpkit.figures import save_figure  # noqa: E402


def test_a_figure_is_written_into_a_new_folder_and_closed(tmp_path):
    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    path = save_figure(fig, tmp_path / "a" / "b" / "fig.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not plt.fignum_exists(fig.number)
    assert [p.name for p in path.parent.iterdir()] == ["fig.png"]      # no temporary file left


def test_a_failed_write_keeps_the_old_file_and_closes_the_figure(tmp_path, monkeypatch):
    path = tmp_path / "fig.png"
    path.write_bytes(b"old")
    fig, _ = plt.subplots()

    def boom(*a, **k):
        raise OSError("disk full")
    monkeypatch.setattr(fig, "savefig", boom)
    with pytest.raises(OSError, match="disk full"):
        save_figure(fig, path)
    assert path.read_bytes() == b"old" and not plt.fignum_exists(fig.number)
