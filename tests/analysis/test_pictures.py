"""The snapshot picture: the file, and the colours where the robot, obstacles and classes are."""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.image import imread
from pinned import FIXED_START

from marl_attn.analysis import pictures
from marl_attn.cli import main
from marl_attn.scenario import ScenarioError, load_scenario
from marl_attn.world.camera import REGIONS
from marl_attn.world.epuck import BODY_RADIUS
from marl_attn.world.palette import COLOURS, GRASS, LINE, OBSTACLE, ROAD
from marl_attn.world.world import World

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
TOL = 3  # [0..255] colour tolerance of a pixel well inside a patch


@pytest.fixture(scope="module")
def world():
    """The paper's world with the robot 0.4 m behind obstacle 0 (it sees road, lines, red).
    The near/far boundary at row 9, which these numbers were measured with (the recipe's row
    2 runs through the red, which the colour check leaves out next to the boundary line)."""
    w = World(load_scenario("paper", **{**FIXED_START, "robot.start.arc_length": 1.2,
                                        "camera.near_far_row": 9}))  # fmt: skip
    yield w
    w.close()


def _render(fig: Figure) -> np.ndarray:
    """(H, W, 3) uint8 pixels of a figure."""
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _pixel(img: np.ndarray, ax, x: float, y: float) -> np.ndarray:
    """The colour at data point (x, y) of ``ax`` (display y runs up, image rows down)."""
    dx, dy = ax.transData.transform((x, y))
    return img[int(img.shape[0] - dy), int(dx)].astype(int)


def _top_figure(world, window=None):
    fig = Figure(figsize=(6, 5), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    pictures.draw_top_view(ax, world, window=window)
    return fig, ax, _render(fig)


def _is_grey(c: np.ndarray) -> bool:
    return int(c.max() - c.min()) < 25 and 110 < c.mean() < 210


def _is_red(c: np.ndarray) -> bool:
    return c[0] > 180 and c[1] < 70 and c[2] < 70


def _colour_ok(c: np.ndarray, cls: int) -> bool:
    return bool(np.all(np.abs(c - COLOURS[cls].astype(int)) <= TOL))


# -- the file ---------------------------------------------------------------------------------
def test_snapshot_writes_a_png_of_the_expected_size(tmp_path):
    out = tmp_path / "new" / "dir" / "snap.png"
    path = pictures.snapshot("paper", out, steps=2)
    assert path == out
    assert out.read_bytes()[:8] == PNG_MAGIC
    img = imread(out)
    w_in, h_in = pictures.FIGSIZE
    assert img.shape == (round(h_in * pictures.DPI), round(w_in * pictures.DPI), 4)
    assert img.shape[:2] == (550, 1500)
    assert sorted(p.name for p in out.parent.iterdir()) == ["snap.png"]  # no temp file left


def test_snapshot_places_the_robot_and_closes_the_world(tmp_path, monkeypatch):
    seen = {}
    real = pictures.snapshot_figure

    def spy(world, steps=0):
        seen["world"], seen["truth"], seen["steps"] = world, world.truth, steps
        return real(world, steps)

    monkeypatch.setattr(pictures, "snapshot_figure", spy)
    pictures.snapshot("paper", tmp_path / "s.png", arc_length=2.0, lane=1, steps=0)
    assert seen["truth"].arc_length == pytest.approx(2.0, abs=0.01)
    assert seen["truth"].lane == 1
    assert not seen["world"]._open
    # On the nearly straight bottom of the road, driving forward adds arc length at its speed.
    pictures.snapshot("paper", tmp_path / "t.png", arc_length=0.3, steps=5)
    moved = seen["truth"].arc_length - 0.3
    speed = seen["world"].truth.speed  # medium: (4.2 rad/s) * 0.02 m wheel radius
    assert seen["steps"] == 5 and seen["truth"].steps == 5
    assert moved == pytest.approx(5 * 0.2 * speed, rel=0.05)


def test_bad_scenario_raises_and_writes_nothing(tmp_path):
    out = tmp_path / "x.png"
    with pytest.raises(ScenarioError, match="no_such_file.yaml"):
        pictures.snapshot(tmp_path / "no_such_file.yaml", out)
    with pytest.raises(ScenarioError):
        pictures.snapshot("paper", out, lane=5)
    with pytest.raises(ValueError, match="steps"):
        pictures.snapshot("paper", out, steps=-1)
    with pytest.raises(IsADirectoryError, match="is a directory"):
        pictures.snapshot("paper", tmp_path)
    assert not out.exists()


def test_cli_snapshot(tmp_path, capsys):
    out = tmp_path / "cli" / "x.png"
    assert main(["snapshot", "paper", "--out", str(out), "--arc-length", "0.5"]) == 0
    assert out.read_bytes()[:8] == PNG_MAGIC
    assert str(out) in capsys.readouterr().out
    assert main(["snapshot", str(tmp_path / "missing.yaml"), "--out", str(out)]) == 2


# -- the top view -----------------------------------------------------------------------------
def test_top_view_robot_grey_obstacles_red_road_and_grass(world):
    fig, ax, img = _top_figure(world)
    pose = world.pose
    assert _is_grey(_pixel(img, ax, pose.x, pose.y))
    assert len(world.obstacles) == 2
    for o in world.obstacles:
        assert _is_red(_pixel(img, ax, o.x, o.y))
    # The raster is not flipped: a lane centre far from the robot is road, beside it grass.
    tr = world.track
    s = (world.truth.arc_length + tr.length / 2) % tr.length
    x, y, _ = tr.pose_at(s, tr.lane_offset(0))
    assert _colour_ok(_pixel(img, ax, x, y), ROAD)
    x, y, _ = tr.pose_at(s, -tr.half_width - 0.15)
    assert _colour_ok(_pixel(img, ax, x, y), GRASS)


def test_top_view_camera_wedge_is_translucent_yellow(world):
    fig, ax, img = _top_figure(world, window=0.8)
    pose = world.pose
    # On the road, half way to the far edge of the view, straight ahead: road tinted yellow.
    d = 0.5 * pictures._footprint_reach(world.camera)
    x, y = pose.x + d * math.cos(pose.yaw), pose.y + d * math.sin(pose.yaw)
    c = _pixel(img, ax, x, y)
    assert c[0] > 60 and c[1] > 50 and c[2] < 40  # yellow over black
    # Behind the robot nothing is tinted.
    x, y = pose.x - d * math.cos(pose.yaw), pose.y - d * math.sin(pose.yaw)
    assert _colour_ok(_pixel(img, ax, x, y), ROAD)


def test_chase_view_ground_colours_match_the_raster(world):
    """Behind the robot (no wedge, body or obstacle there) each pixel shows its cell's class."""
    fig, ax, img = _top_figure(world, window=0.3)
    tr, pose = world.track, world.pose
    res = tr.spec.resolution
    x0, y0, _, _ = tr.bounds
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    seen, checked = set(), 0
    for gx in np.linspace(-0.28, 0.28, 40):
        for gy in np.linspace(-0.28, 0.28, 40):
            if gx * c + gy * s > -2 * BODY_RADIUS:
                continue  # ahead of the robot's back: body, arrow or wedge
            x, y = pose.x + gx, pose.y + gy
            col, row = int((x - x0) / res), int((y - y0) / res)
            block = tr.raster[row - 2 : row + 3, col - 2 : col + 3]
            if not np.all(block == block[2, 2]):
                continue
            cls = int(block[2, 2])
            assert _colour_ok(_pixel(img, ax, x, y), cls), (x, y, cls)
            seen.add(cls)
            checked += 1
    assert checked > 300 and {ROAD, GRASS, LINE} <= seen


def test_chase_view_is_centred_on_the_robot(world):
    fig, ax, img = _top_figure(world, window=0.5)
    pose = world.pose
    assert ax.get_xlim() == pytest.approx((pose.x - 0.5, pose.x + 0.5))
    assert ax.get_ylim() == pytest.approx((pose.y - 0.5, pose.y + 0.5))
    assert _is_grey(_pixel(img, ax, pose.x, pose.y))
    o = world.obstacles[0]
    assert math.hypot(o.x - pose.x, o.y - pose.y) < 0.45
    assert _is_red(_pixel(img, ax, o.x, o.y))


# -- the camera view --------------------------------------------------------------------------
def _interior_pixels(classes: np.ndarray, camera) -> list[tuple[int, int]]:
    """(row, col) whose 3 x 3 neighbourhood has one class and one region."""
    h, w = classes.shape
    ids = camera.region_id.reshape(h, w)
    out = []
    for r in range(1, h - 1):
        for c in range(1, w - 1):
            block = classes[r - 1 : r + 2, c - 1 : c + 2]
            reg = ids[r - 1 : r + 2, c - 1 : c + 2]
            if np.all(block == block[1, 1]) and np.all(reg == reg[1, 1]):
                out.append((r, c))
    return out


def _check_camera_colours(img, ax, classes, camera) -> set[int]:
    pix = _interior_pixels(classes, camera)
    assert len(pix) > 200
    seen = set()
    for r, c in pix:
        cls = int(classes[r, c])
        colour = _pixel(img, ax, c, r)
        assert _colour_ok(colour, cls), (r, c, cls, colour)
        seen.add(cls)
    return seen


def test_camera_panel_colours_match_the_class_map(world):
    fig = Figure(figsize=(6, 5), dpi=100)
    ax = fig.add_subplot()
    classes = world.sensing.classes
    pictures.draw_camera(ax, classes, world.camera)
    img = _render(fig)
    seen = _check_camera_colours(img, ax, classes, world.camera)
    assert {ROAD, OBSTACLE} <= seen and len(seen) >= 3


def test_snapshot_figure_camera_panel_and_title(world):
    fig = pictures.snapshot_figure(world, steps=0)
    top, cam, ir = fig.axes
    img = _render(fig)
    assert img.shape[:2] == (550, 1500)
    _check_camera_colours(img, cam, world.sensing.classes, world.camera)
    assert _is_grey(_pixel(img, top, world.pose.x, world.pose.y))
    title = fig.get_suptitle()
    assert "paper" in title and "s = 1.20 m" in title and "lane 0" in title
    assert "0 medium steps" in title
    heights = [b.get_height() + b.get_y() for b in ir.patches]
    assert heights == pytest.approx(np.maximum(world.sensing.ir_raw, pictures.IR_FLOOR))


def test_camera_grid_labels_and_highlight(world):
    cam = world.camera
    ids = cam.region_id.reshape(cam.height, cam.width)
    fig = Figure()
    ax = fig.add_subplot()
    regions = world.sensing.regions
    pictures.draw_camera(ax, world.sensing.classes, cam, regions=regions, highlight=("MN", 4))
    # Grid lines at the near/far split and at the column thirds of region_id.
    ys = sorted({ln.get_ydata()[0] for ln in ax.lines if ln.get_ydata()[0] == ln.get_ydata()[1]})
    xs = sorted({ln.get_xdata()[0] for ln in ax.lines if ln.get_xdata()[0] == ln.get_xdata()[1]})
    assert ys == [cam.near_far_row - 0.5]
    cols = [c - 0.5 for c in range(1, cam.width) if ids[0, c] != ids[0, c - 1]]
    assert xs == cols and len(cols) == 2
    # Each region labelled with its name and its four fractions.
    texts = {t.get_text().split("\n")[0]: t.get_text() for t in ax.texts}
    assert set(REGIONS) <= set(texts)
    for k, name in enumerate(REGIONS):
        for f in regions[k]:
            assert f"{f:.2f}" in texts[name]
    # Highlighted MN and LF outlined exactly around their pixels.
    rects = sorted((r.get_x(), r.get_y(), r.get_width(), r.get_height()) for r in ax.patches)
    want = []
    for k in (0, 4):
        rows, cols_k = np.nonzero(ids == k)
        want.append((cols_k.min() - 0.5, rows.min() - 0.5, np.ptp(cols_k) + 1, np.ptp(rows) + 1))
    assert rects == sorted(want)
