"""The movie (fractalcrush.plot.movie, ``fractalcrush animate``) and the explorer
(fractalcrush.plot.explorer): frames painted over the last equal the engine's picture of the sample
as it was, every frame says the stress its marker shows, the colours keep their meaning, the
GIF and the MP4 read back, and the explorer draws each new view at full detail."""

import re
import subprocess

import imageio_ffmpeg
import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.animation import FuncAnimation
from PIL import Image

from fractalcrush import Sample, cli, plot
from fractalcrush.plot._toolkit import sigma0
from fractalcrush.plot.movie import MARKER_GID, Movie, frame_increments, write

SMALL = {"grid": (2, 2), "seed": 3}
#: Frames of 440 × 200 pixels (11 × 5 inches at 40 dpi): a picture of some 150 pixels a side.
DPI = 40


@pytest.fixture(scope="module")
def small():
    """A 2 × 2 grid of a few hundred triangles: every triangle covers pixel centres of the
    movie's picture (about 150 pixels a side), so a frame painted over the last must equal
    the engine's picture of a sample stopped at that increment, pixel for pixel."""
    s = Sample(**SMALL)
    s.compress(until_triangles=400)
    return s


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    args = ["--until-triangles", "3000", "--quiet", "--no-figures"]
    rc = cli.main(["run", "--out", str(out), *args])
    assert rc == 0
    return out


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


def stress_on(movie: Movie) -> float:
    m = re.search(r"σ/σ₀ = ([0-9.e+-]+)", movie.state.get_text())
    assert m, movie.state.get_text()
    return float(m.group(1))


def test_frames_are_spaced_evenly_in_log_stress(small):
    h = small.history
    n = len(h)
    assert n > 40
    for frames in (2, 7, 25, n):
        incs = frame_increments(h, frames)
        assert len(incs) == frames
        # the first frame is the grid before any crushing
        assert incs[-1] == n and np.all(np.diff(incs) > 0) and incs[0] == 0
    np.testing.assert_array_equal(frame_increments(h, 1), [n])
    np.testing.assert_array_equal(frame_increments(h, n + 5), np.arange(0, n + 1))
    # after the first, each frame is the first increment to reach its share of log stress
    # (stress rises by the factor 1.01 or less per increment here, so no two targets meet
    # one increment)
    incs = frame_increments(h, 11)[1:]
    log_s = np.log(h.stress)
    targets = np.linspace(log_s[0], log_s[-1], 10)
    for inc, t in zip(incs[:-1], targets[:-1], strict=True):
        assert log_s[inc - 1] >= t - 1e-12
        assert inc == 1 or log_s[inc - 2] < t
    for bad in (0, -3, 2.5, True):
        with pytest.raises(ValueError, match="frames"):
            frame_increments(h, bad)


def test_each_frame_painted_over_the_last_is_the_picture_of_that_increment(small):
    movie = Movie(small, dpi=DPI)
    incs = frame_increments(small.history, 6)
    replay = Sample(**SMALL)
    for k in incs:
        movie.show(int(k))
        replay.compress(increments=int(k) - replay.n_increments)
        want = replay.raster("size", pixels=movie.pixels)
        got = movie.values
        np.testing.assert_array_equal(got, want, err_msg=f"increment {k}")
    # and an earlier increment starts the picture again rather than painting over
    movie.show(int(incs[1]))
    again = Sample(**SMALL)
    again.compress(increments=int(incs[1]))
    np.testing.assert_array_equal(movie.values, again.raster("size", pixels=movie.pixels))


def test_each_frame_says_what_its_marker_shows(small):
    movie = Movie(small, dpi=DPI)
    h = small.history
    s0 = sigma0(h)
    (marker,) = [ln for ln in movie.curve_ax.get_lines() if ln.get_gid() == MARKER_GID]
    movie.show(0)  # before any crushing: the initial grid, no point on the curve yet
    assert not len(marker.get_xdata()) and "before any crushing" in movie.state.get_text()
    np.testing.assert_array_equal(movie.values, Sample(**SMALL).raster("size", pixels=movie.pixels))
    for k in frame_increments(h, 8)[1:]:
        movie.show(int(k))
        x, y = marker.get_data()
        assert len(x) == 1
        np.testing.assert_allclose(stress_on(movie), x[0], rtol=5e-4)  # 4 digits written
        np.testing.assert_allclose(x[0], h.stress[k - 1] / s0)
        np.testing.assert_allclose(y[0], h.void_ratio()[k - 1])
        text = movie.state.get_text()
        assert f"{int(h.n_triangles[k - 1]):,} triangles" in text
        fit = h.fractal_dimension(int(k) - 1)
        assert (f"D = {fit.dimension:.2f}" in text) == fit.is_fractal


def test_the_colours_keep_their_meaning(small):
    movie = Movie(small, dpi=DPI)
    cbar = movie.colorbar
    limits = cbar.get_ylim()
    hi = int(np.flatnonzero(small.counts_by_order())[-1])
    assert movie.hi == hi and movie.lo == 0
    lut = movie._lut.copy()
    for k in frame_increments(small.history, 5):
        movie.show(int(k))
        movie.frame()
        assert cbar.get_ylim() == limits
        np.testing.assert_array_equal(movie._lut, lut)
        values = movie.values
        rgba = movie.image.get_array()
        inside = values >= 0
        # order r has colour lut[r] in every frame, though the early frames hold few orders
        np.testing.assert_array_equal(np.asarray(rgba)[inside], lut[values[inside]])


def test_a_blitted_frame_equals_a_full_draw(small):
    movie = Movie(small, dpi=DPI)
    k = int(frame_increments(small.history, 3)[1])
    movie.show(1)
    movie.frame()
    movie.show(k)
    blitted = movie.frame()
    for a in movie.animated:
        a.set_animated(False)
    movie.figure.canvas.draw()
    full = np.asarray(movie.figure.canvas.buffer_rgba())[..., :3]
    # the same up to anti-aliasing where edges meet (a few hundred of 550,000 pixels)
    assert blitted.shape == full.shape
    assert np.count_nonzero((blitted != full).any(axis=2)) < 0.002 * blitted[..., 0].size


def test_gif_reads_back_frame_for_frame(tmp_path, small):
    out = tmp_path / "crush.gif"
    assert write(small, out, frames=4, fps=5, dpi=DPI) == 4
    with Image.open(out) as im:
        assert im.n_frames == 4 and im.info["duration"] == 200 and im.info["loop"] == 0
        check_gif(im, Movie(small, dpi=DPI), frame_increments(small.history, 4))


def check_gif(im, movie, incs):
    for f, k in enumerate(incs):
        movie.show(int(k))
        rgb = movie.frame()
        im.seek(f)
        back = np.asarray(im.convert("RGB"))
        assert back.shape == rgb.shape
        # the colour map's colours are in the palette exactly: every pixel of one reads back
        # exact (the others, anti-aliasing, as the nearest colour of the palette)
        code = (rgb.astype(np.int64) * [65536, 256, 1]).sum(axis=2)
        lut = (movie._lut[:, :3].astype(np.int64) * [65536, 256, 1]).sum(axis=1)
        of_map = np.isin(code, lut)
        assert of_map.mean() > 0.1  # the picture, the colour bar: a good part of the frame
        np.testing.assert_array_equal(back[of_map], rgb[of_map], err_msg=f"frame {f}")
        assert np.mean(np.all(back == rgb, axis=2)) > 0.97


def test_mp4_reads_back(tmp_path, small):
    out = tmp_path / "crush.mp4"
    assert write(small, out, frames=3, fps=10, dpi=DPI) == 3
    n, _secs = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert n == 3
    w, h = 440, 200  # 11 × 5 inches at 40 dpi
    decoded = subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-i", str(out)]
        + ["-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
        capture_output=True,
        check=True,
    ).stdout
    assert len(decoded) == 3 * w * h * 3
    last = np.frombuffer(decoded, dtype=np.uint8).reshape(3, h, w, 3)[-1]
    movie = Movie(small, dpi=DPI)
    movie.show(len(small.history))
    rgb = movie.frame()
    # lossy, but the same picture: a mean error of a few grey levels
    assert np.abs(last[: rgb.shape[0], : rgb.shape[1]].astype(int) - rgb).mean() < 6


def test_animate_command_from_a_run_folder(tmp_path, run_dir, capsys):
    out = tmp_path / "m.gif"
    rc = cli.main(["animate", str(run_dir), "--out", str(out), "--frames", "3", "--dpi", "30"])
    assert rc == 0
    assert "3 frames" in capsys.readouterr().out
    with Image.open(out) as im:
        assert im.n_frames == 3 and im.size == (330, 150)
    rc = cli.main(
        ["animate", str(run_dir), "--out", str(out), "--frames", "2", "--quiet"]
        + ["--extent", "0.2,0.4,0.2,0.4", "--dpi", "30"]
    )
    assert rc == 0 and capsys.readouterr().out == ""
    with Image.open(out) as im:
        assert im.n_frames == 2


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--out", "m.avi"], "--out must end in .gif or .mp4"),
        (["--out", "m.gif", "--extent", "1,0,0,1"], "x0 < x1"),
        (["--out", "m.gif", "--frames", "0"], "must be >= 1"),
        (["--out", "m.gif", "--fps", "0"], "fps must be a number in"),
        (["--out", "m.gif", "--dpi", "5"], "dpi must be an integer in"),
    ],
)
def test_animate_command_refuses_bad_arguments(tmp_path, run_dir, capsys, args, message):
    args = [a if a != "m.gif" and a != "m.avi" else str(tmp_path / a) for a in args]
    try:
        rc = cli.main(["animate", str(run_dir), *args])
    except SystemExit as e:  # refused by the argument parser
        rc = e.code
    assert rc == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not list(tmp_path.iterdir())


def test_animate_command_needs_a_run_folder(tmp_path, capsys):
    assert cli.main(["animate", str(tmp_path / "none"), "--out", "m.gif"]) == cli.EXIT_USAGE
    assert "no such folder" in capsys.readouterr().err
    assert cli.main(["animate", str(tmp_path), "--out", "m.gif"]) == cli.EXIT_USAGE
    assert "run.json" in capsys.readouterr().err


def test_plot_animate_is_a_funcanimation(tmp_path, small):
    anim = plot.animate(small, frames=3, fps=4, dpi=30)
    assert isinstance(anim, FuncAnimation)
    out = tmp_path / "nb.gif"
    anim.save(out, writer="pillow")
    with Image.open(out) as im:
        assert im.n_frames == 3 and im.info["duration"] == 250
    assert anim.movie.shown == len(small.history)


def test_plot_animate_from_a_run_folder_at_given_increments(tmp_path, run_dir):
    anim = plot.animate(run_dir, increments=[1, 2, 40], dpi=30)
    anim.save(tmp_path / "a.gif", writer="pillow")
    assert anim.movie.shown == 40
    with pytest.raises(ValueError, match="ascending integers"):
        plot.animate(run_dir, increments=[3, 2])


def test_coloured_by_coordination_each_frame_is_the_picture_of_that_increment(small):
    """Co-ordination changes without a split (a neighbour's split adds a contact), so each
    frame repaints the triangles whose C grew, from the sample as it was (`Sample.replay`)."""
    movie = Movie(small, color_by="coordination", dpi=DPI)
    replay = Sample(**SMALL)
    repainted = 0
    for k in frame_increments(small.history, 5):
        movie.show(int(k))
        repainted += movie.repainted
        replay.compress(increments=int(k) - replay.n_increments)
        want = replay.raster("coordination", pixels=movie.pixels)
        np.testing.assert_array_equal(movie.values, want)
    assert repainted > 0  # old triangles whose C grew were painted again
    assert movie.lo == 3 and movie.hi == small.coordination[small.leaves()].max()


# -- the explorer -----------------------------------------------------------------------------
def test_explore_redraws_each_new_view_at_full_detail():
    s = Sample(seed=1)
    s.compress(until_triangles=5_000)
    _, ax = plt.subplots(figsize=(4.0, 3.6), dpi=72, layout="constrained")
    fig = plot.explore(s, ax=ax)
    ex = fig.explorer
    ax = fig.axes[0]
    fig.canvas.draw()
    fig.canvas.draw()  # (the constrained layout settles: the axes may shrink by a pixel)
    drawn = ex.redraws
    assert drawn in (2, 3)  # at making, then at the laid-out axes' pixels
    box = ax.get_window_extent()
    assert ex.pixels == (round(box.width), round(box.height))
    np.testing.assert_array_equal(ex.values, s.raster("size", pixels=ex.pixels, extent=ex.window))
    cbar_limits = fig.axes[-1].get_ylim()
    fig.canvas.draw()
    assert ex.redraws == drawn  # the same view: no new picture
    # deep into one corner: the picture is drawn anew for the window, at the axes' pixels
    leaves = s.leaves()
    finest = leaves[np.argmax(s.size_orders[leaves])]
    (cx, cy) = s.vertices([finest])[0].mean(axis=0)
    side = 4 * s.size(finest)
    ax.set_xlim(cx - side, cx + side)
    ax.set_ylim(cy - side, cy + side)
    fig.canvas.draw()
    # a picture for each limit set, and one more if the layout then resized the axes (their
    # tick labels changed): the last is the view at the axes' own pixels
    assert drawn + 2 <= ex.redraws <= drawn + 3
    drawn = ex.redraws
    box = ax.get_window_extent()
    assert ex.pixels == (round(box.width), round(box.height))
    assert ex.window == pytest.approx((cx - side, cx + side, cy - side, cy + side))
    want = s.raster("size", pixels=ex.pixels, extent=ex.window)
    np.testing.assert_array_equal(ex.values, want)
    np.testing.assert_array_equal(
        np.asarray(ex.image.get_array())[want >= 0], ex.lut[want[want >= 0]]
    )
    # full detail: the finest triangle spans many pixels here, and shows its own order
    assert np.count_nonzero(want == s.size_orders[finest]) > 50
    assert fig.axes[-1].get_ylim() == cbar_limits  # the colour bar stays
    assert any(c.get_gid() == "initial-grid" for c in ax.collections)  # and the grid
    # a pan: drawn again
    ax.set_xlim(cx, cx + 2 * side)
    fig.canvas.draw()
    assert drawn + 1 <= ex.redraws <= drawn + 2
    np.testing.assert_array_equal(ex.values, s.raster("size", pixels=ex.pixels, extent=ex.window))


def test_explore_refuses_bad_colouring():
    with pytest.raises(ValueError, match="color_by"):
        plot.explore(Sample(), color_by="order")


def test_a_block_of_tetrahedra_is_refused_in_one_line():
    """A movie draws the plane's Figure 12; a 3-D sample is drawn by its sections."""
    s = Sample(grid=(1, 1, 1), seed=0)
    s.compress(increments=3)
    with pytest.raises(ValueError, match="block of tetrahedra is drawn by its sections"):
        plot.animate(s)


def test_a_movie_into_a_folder_is_refused_before_any_frame(tmp_path, small, monkeypatch):
    """``--out m.gif`` that is a folder failed after the whole movie, leaving ``m.gif.part``:
    now refused before a frame is drawn, nothing left behind."""
    (tmp_path / "m.gif").mkdir()
    drawn = []
    monkeypatch.setattr(Movie, "frame", lambda self: drawn.append(1))
    with pytest.raises(ValueError, match="is a folder"):
        write(small, tmp_path / "m.gif", frames=3, dpi=DPI)
    with pytest.raises(ValueError, match="not a folder"):
        write(small, tmp_path / "none" / "m.gif", frames=3, dpi=DPI)
    assert drawn == [] and sorted(p.name for p in tmp_path.iterdir()) == ["m.gif"]


def test_a_run_json_that_is_a_fifo_is_refused_not_waited_on(tmp_path, run_dir):
    import os
    import shutil
    import signal

    folder = tmp_path / "run"
    folder.mkdir()
    shutil.copy(run_dir / "checkpoint.fcs", folder)
    os.mkfifo(folder / "run.json")
    signal.alarm(20)  # (a hang fails the test rather than stopping the suite)
    try:
        with pytest.raises(ValueError, match="not a regular file"):
            plot.animate(folder, frames=2, dpi=30)
    finally:
        signal.alarm(0)


def test_gif_and_mp4_are_written_by_the_libraries(tmp_path, small, monkeypatch):
    """The GIF is Pillow's ``save_all``, the MP4 imageio-ffmpeg's ``write_frames``."""
    from PIL import Image as PILImage

    calls = []
    real_save = PILImage.Image.save
    monkeypatch.setattr(
        PILImage.Image,
        "save",
        lambda self, *a, **k: calls.append(("save", k.get("save_all"))) or real_save(self, *a, **k),
    )
    real_write = imageio_ffmpeg.write_frames
    monkeypatch.setattr(
        imageio_ffmpeg,
        "write_frames",
        lambda *a, **k: calls.append(("write_frames", a[1])) or real_write(*a, **k),
    )
    write(small, tmp_path / "a.gif", frames=2, dpi=DPI)
    write(small, tmp_path / "a.mp4", frames=2, dpi=DPI)
    assert calls == [("save", True), ("write_frames", (440, 200))]
