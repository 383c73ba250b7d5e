"""The figures a person looks at say what they show: a title, labelled axes with units, a colour bar that names
its quantity, a legend that covers no data; the mode shapes signed, so that their nodal lines show. Each figure is
drawn (Agg) into a file and read back from the matplotlib Figure its function returns."""

import cv2
import numpy as np
import pytest
from PIL import Image

from facemodes.capture import expressions, face, phantom
from facemodes.coding import projection as coding
from facemodes.fem.modal_basis import modal_basis
from facemodes.io.mesh import vertex_normals
from facemodes.io.rig import Rig
from facemodes.io.statistics import ExpressionStatistics
from facemodes.report import avatar, figures


def rendered(fig):
    """The figure drawn again on an Agg canvas (pyplot leaves a closed figure a bare one), for its layout."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    fig.canvas.draw()
    return fig


def texts(fig) -> list[str]:
    """The figure's title and every axes' titles, as drawn."""
    out = [fig.get_suptitle()]
    for ax in fig.axes:
        out += [ax.get_title(loc) for loc in ("center", "left", "right")]
    return [t for t in out if t]


def colour_bars(fig) -> list:
    # Colorbar keeps itself on its axes as _colorbar (matplotlib >= 3.6): the only way back from a figure.
    return [ax._colorbar for ax in fig.axes if getattr(ax, "_colorbar", None) is not None]


def colour_bar_label(bar) -> str:
    return bar.ax.get_ylabel() if bar.orientation == "vertical" else bar.ax.get_xlabel()


def panels(fig) -> list:
    return [ax for ax in fig.axes if getattr(ax, "_colorbar", None) is None]


def covered(ax) -> list[str]:
    """What of the axes' data its legend's box overlaps, as drawn: lines, filled bands, bars."""
    renderer = ax.figure.canvas.get_renderer()
    box = ax.get_legend().get_window_extent(renderer)
    hit = []
    for line in ax.lines:
        if line.get_transform().transform_path(line.get_path()).intersects_bbox(box, filled=False):
            hit.append(f"line {line.get_label()}")
    for band in ax.collections:
        for path in band.get_paths():
            if band.get_transform().transform_path(path).intersects_bbox(box, filled=True):
                hit.append(f"band {band.get_label()}")
    for bar in ax.patches:
        if np.isfinite(bar.get_height()) and bar.get_window_extent(renderer).overlaps(box):
            hit.append(f"bar {bar.get_label()}")
    return hit


def inside_figure(fig, artist) -> bool:
    """Whether the artist is on the canvas: for pictures saved as drawn (the GIF's frames, the front views), where
    save_figure's tight box does not grow the canvas to what sticks out."""
    renderer = fig.canvas.get_renderer()
    box, frame = artist.get_window_extent(renderer), fig.bbox
    return box.x0 >= frame.x0 - 1 and box.x1 <= frame.x1 + 1 and box.y0 >= frame.y0 - 1 and box.y1 <= frame.y1 + 1


@pytest.fixture(scope="module")
def basis():
    v, f = face.face_mesh(300)
    return modal_basis(v, f, n_modes=6)


def test_mode_shapes_show_the_signed_normal_displacement_with_nodal_lines(basis, tmp_path):
    fig = figures.plot_mode_shapes(basis, tmp_path / "mode_shapes.png")
    assert (tmp_path / "mode_shapes.png").stat().st_size > 10000
    assert "mode" in fig.get_suptitle().lower()
    normals = vertex_normals(basis.vertices, basis.faces)
    normals *= np.sign((normals @ [0.0, 0.0, 1.0]).sum())  # toward the viewer: face_mesh looks along +z
    drawn = [ax for ax in panels(fig) if ax.collections]
    assert len(drawn) == 6
    for i, ax in enumerate(drawn):
        assert f"mode {i + 1}" in ax.get_title() and f"{basis.frequency_hz[i]:.3g} Hz" in ax.get_title()
        art = ax.collections[0]
        values = np.asarray(art.get_array())
        normal = (basis.shapes[i] * normals).sum(axis=1)
        # The colour is the normal component (up to a scale), positive toward the viewer: not the magnitude.
        assert np.corrcoef(values, normal)[0, 1] > 0.999 and (values * normal >= 0).all(), i
        lo, hi = art.get_clim()
        assert lo == -hi and hi >= np.abs(values).max() - 1e-12, i  # symmetric about zero
        # Every one of these modes has a nodal line: both signs, each a good part of the scale.
        assert values.min() < -0.3 * hi and values.max() > 0.3 * hi, i
        assert min(art.cmap(art.norm(0.0))[:3]) > 0.9, i  # zero (the nodal line) is white
    labels = [colour_bar_label(bar) for bar in colour_bars(fig)]
    assert len(labels) == 1 and "normal" in labels[0] and "relative" in labels[0]


def test_frequencies_say_what_they_are(basis, tmp_path):
    fig = figures.plot_frequencies(basis, tmp_path / "frequencies.png", label="actor1")
    ax = fig.axes[0]
    rendered(fig)
    assert "frequenc" in ax.get_title().lower()
    assert "mode number" in ax.get_xlabel() and "Hz" in ax.get_ylabel()
    assert covered(ax) == []


def truncation_curves():
    """Errors of six takes as a good basis gives them: every curve falls across the whole plot."""
    ks = np.unique(np.linspace(1, 40, 25).astype(int))
    x = (ks - 1) / 39
    spread = np.linspace(-0.05, 0.05, 6)[:, None]
    return ks, {"natural modes": np.clip(1.0 - 0.7 * x + spread, 0, 1),
                "semantic modes, each take held out": np.clip(np.exp(-3 * x) + spread, 0, 1),
                "semantic modes, in-sample (made from these takes)": np.clip(0.9 * np.exp(-5 * x) + spread, 0, 1)}


def test_truncation_has_a_title(tmp_path):
    ks, curves = truncation_curves()
    fig = figures.plot_truncation(ks, curves, tmp_path / "truncation.png")
    title = " ".join(texts(fig)).lower()
    assert "error" in title and "coordinates" in title
    assert "%" in fig.axes[0].get_ylabel() and "coordinates" in fig.axes[0].get_xlabel()


def test_truncation_legend_covers_no_curve(tmp_path):
    ks, curves = truncation_curves()
    fig = figures.plot_truncation(ks, curves, tmp_path / "truncation.png")
    rendered(fig)
    ax = fig.axes[0]
    assert covered(ax) == []
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert all(label in legend for label in curves)


def test_coordinates_say_what_they_are(tmp_path):
    rng = np.random.default_rng(0)
    stats = ExpressionStatistics(["smile", "sad"], np.array([3, 2]), rng.normal(size=(2, 12)),
                                 rng.uniform(0.1, 0.2, (2, 12)), np.array([0.1, 0.2]))
    fig = figures.plot_coordinates(stats, tmp_path / "coordinates.png")
    assert "coordinates" in fig.get_suptitle().lower()
    assert [ax.get_title(loc="left") for ax in fig.axes] == ["smile (3 takes)", "sad (2 takes)"]
    assert all("mm" in ax.get_ylabel() for ax in fig.axes) and "mode number" in fig.axes[-1].get_xlabel()


def test_confusion_says_what_it_is(tmp_path):
    fig = figures.plot_confusion(np.array([[3, 0], [1, 2]]), ["smile", "sad"], tmp_path / "confusion.png")
    ax = panels(fig)[0]
    assert "recognition" in ax.get_title() and "%" in ax.get_title()
    assert "expression" in ax.get_xlabel() and "expression" in ax.get_ylabel()
    assert [colour_bar_label(bar) for bar in colour_bars(fig)] == ["takes"]


def test_calibration_legend_covers_no_bar(tmp_path):
    views = [{"name": f"{i:02d}", "used": i != 3, "rms_left_px": 0.30 + 0.01 * (i % 3), "rms_right_px": 0.31}
             for i in range(12)]
    camera = phantom.make_rig(0, (320, 256)).left
    rig = Rig((320, 256), camera, camera, np.eye(3), [100.0, 0, 0], backend="opencv", rms_px=0.3,
              epipolar_rms_px=0.1, views=views)
    fig = figures.plot_calibration(rig, tmp_path / "calibration.png")
    rendered(fig)
    ax = fig.axes[0]
    assert "reprojection" in ax.get_title() and "px" in ax.get_title()
    assert "px" in ax.get_ylabel() and ax.get_xlabel()
    assert covered(ax) == []


# ---------------------------------------------------------------- the avatar's pictures


@pytest.fixture(scope="module")
def actor():
    """A small phantom actor: 300 nodes, two expressions of two takes."""
    shape = face.actor_shape(1)
    v, f = face.face_mesh(300, shape)
    basis = modal_basis(v, f, n_modes=6)
    M = basis.mass_translational
    d = np.array([expressions.displacement(v, name, shape, actor_seed=1, take=t)
                  for name in ("smile", "sad") for t in range(2)])
    valid = np.ones(d.shape[:2], bool)
    takes = [f"{name}/take{t + 1}" for name in ("smile", "sad") for t in range(2)]
    names, means = coding.expression_means(d, valid, [t.split("/")[0] for t in takes], basis.shapes, M)
    body = avatar.semantic_avatar(names, means, coding.semantic_basis(means, basis.shapes, M), M, d, valid, takes)
    grey = np.full(len(v), 0.6)
    return dict(v=v, f=f, d=d, valid=valid, body=body, grey=grey)


def test_avatar_figure_names_each_expression_and_its_colour(actor, tmp_path):
    body = actor["body"]
    fig = avatar.plot_avatars(tmp_path / "avatar.png", actor["v"], actor["f"], body, actor["grey"])
    assert fig.get_suptitle()
    for name in body.expressions:
        assert any(t.startswith(name) for t in texts(fig)), name
    labels = [colour_bar_label(bar) for bar in colour_bars(fig)]
    assert len(labels) == 1 and "mm" in labels[0]


def test_avatar_fields_figure_has_a_colour_bar_in_mm_for_each_scale(actor, tmp_path):
    body = actor["body"]
    fig = avatar.plot_fields(tmp_path / "fields.png", actor["v"], actor["f"], body, actor["d"], actor["valid"])
    assert fig.get_suptitle()
    for name in body.expressions:
        assert any(t.startswith(name) for t in texts(fig)), name
    labels = [colour_bar_label(bar) for bar in colour_bars(fig)]
    assert len(labels) == 2 and all("mm" in label for label in labels)


def test_front_view_is_titled_with_its_expression(actor, tmp_path):
    body = actor["body"]
    fig = avatar.write_front_view(tmp_path / "smile.png", actor["v"], actor["f"], actor["grey"], body.displacement[0],
                                  title="smile")
    rendered(fig)
    assert any("smile" in t for t in texts(fig) + [t.get_text() for t in fig.texts])
    assert all(inside_figure(fig, t) for t in fig.texts)
    assert cv2.imread(str(tmp_path / "smile.png")).shape == (600, 480, 3)  # the size docs/avatar-files.md gives


def test_animation_is_titled_and_has_a_colour_bar_in_mm(actor, tmp_path):
    field = actor["body"].displacement[0]
    fig, draw = avatar.animation_figure(actor["v"], actor["f"], field, frames=3, name="smile",
                                        note="2 semantic coordinates")
    largest = np.linalg.norm(field, axis=1).max()
    for i in range(3):
        draw(i)
        rendered(fig)
        title = " ".join(texts(fig))
        assert "smile" in title and "2 semantic coordinates" in title, i
        bars = colour_bars(fig)
        assert len(bars) == 1 and "mm" in colour_bar_label(bars[0]), i
        assert bars[0].mappable.get_clim() == pytest.approx((0, largest)), i  # one scale for every frame
        titles = [ax.title for ax in fig.axes if ax.get_title()] + ([fig._suptitle] if fig.get_suptitle() else [])
        assert all(inside_figure(fig, t) for t in titles), i
    paths = avatar.write_animation(tmp_path / "anim", actor["v"], actor["f"], field, frames=3, name="smile")
    with Image.open(paths["gif"]) as gif:
        assert gif.n_frames == 3


def test_model_fit_legend_covers_no_curve(tmp_path):
    """A basis that codes little stays near 100 % across the plot: no corner of the axes is free of curves."""
    from facemodes.coding.model_fit import plot_comparison

    ks = [5, 10, 20, 50]
    curves = {"natural modes": np.full((3, 4), 0.99), "fitted": np.array([[0.9, 0.7, 0.5, 0.3]] * 3),
              "generic": np.array([[0.95, 0.8, 0.6, 0.4]] * 3)}
    fig = rendered(plot_comparison(ks, curves, tmp_path / "model_fit.png"))
    assert covered(fig.axes[0]) == [] and texts(fig)
