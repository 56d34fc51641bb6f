"""Figures are written atomically, like every other result."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

from chainode.plotting import save_figure  # noqa: E402


def test_save_figure_writes_and_closes(tmp_path):
    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    out = save_figure(fig, tmp_path / "a.png")
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert not plt.fignum_exists(fig.number)
    assert [p.name for p in tmp_path.iterdir()] == ["a.png"]


def test_an_interrupted_figure_write_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "a.png"
    target.write_bytes(b"old figure")
    fig, _ = plt.subplots()
    real = fig.savefig

    def half_written(fname, **kw):
        real(fname, **kw)
        raise KeyboardInterrupt

    monkeypatch.setattr(fig, "savefig", half_written)
    with pytest.raises(KeyboardInterrupt):
        save_figure(fig, target)
    assert target.read_bytes() == b"old figure"
    assert [p.name for p in tmp_path.iterdir()] == ["a.png"]
    plt.close(fig)


def test_save_figure_needs_a_path():
    fig, _ = plt.subplots()
    with pytest.raises(ValueError, match="^path"):
        save_figure(fig, 3)
    plt.close(fig)
