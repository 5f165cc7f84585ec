"""Pictures of the world: a top view of the road, the robot's camera view, its IR readings.

``snapshot(scenario, out)`` builds a :class:`~marl_attn.world.world.World`, optionally drives
some medium steps, and writes one PNG with three panels:

1. the road from above (the ground-class raster in the palette colours), the robot as a grey
   disc with a heading arrow and a translucent wedge of its camera's ground footprint, the
   other robots as red squares;
2. the robot's camera view (its class map) with the six-region grid, each region labelled
   with its fractions of road, line, obstacle and grass;
3. the eight raw IR readings ps0..ps7.

:func:`draw_top_view` and :func:`draw_camera` draw panels 1 and 2 on any matplotlib axes, so
other renderers can reuse them. Only the object-oriented matplotlib API is used (``Figure`` and
``FigureCanvasAgg``), so no pyplot state is touched. Units: metres and radians in the world,
pixels in the camera image.
"""

from __future__ import annotations

import math
import os
import uuid
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, FancyArrow, Patch, Polygon, Rectangle, Wedge

from marl_attn.world.camera import REGIONS
from marl_attn.world.epuck import BODY_RADIUS, MOTOR_ACTIONS
from marl_attn.world.ir import MAX_RAW, SENSORS, TABLE
from marl_attn.world.palette import CLASS_NAMES, COLOURS, OBSTACLE, STATE_CLASSES

FIGSIZE = (15.0, 5.5)  # [in] at DPI: a 1500 x 550 px picture
DPI = 100
#: (left, bottom, width, height) [px] of the top view, camera and IR panels in the figure.
PANELS = ((60, 75, 520, 410), (625, 85, 470, 360), (1195, 85, 290, 390))
ROBOT_GREY = (0.62, 0.62, 0.66)
ROBOT_EDGE = (0.15, 0.15, 0.18)
WEDGE_COLOUR = (1.0, 0.85, 0.1)  # the camera's footprint, drawn translucent
WEDGE_ALPHA = 0.35
HIGHLIGHT = (1.0, 0.85, 0.0)
GRID_COLOUR = (1.0, 0.25, 1.0)  # magenta: no class has it
ROAD_MARGIN = 0.25  # [m] of grass shown around the road in the whole-road view
_SHORT = {"road": "road", "line": "line", "obstacle": "obst", "grass": "grass"}
IR_FLOOR = 30.0  # [raw] bottom of the IR panel's log axis
LABEL_PT = (4.5, 7.5)  # [pt] smallest and largest font of the region labels
MONO_WIDTH = 0.66  # [em] advance of a monospace character, with a little room between labels
IR_TICKS = (50, 100, 200, 500, 1000, 2000, 4095)  # [raw]
NOTHING_RAW = float(TABLE[-1, 1])  # [raw] what a sensor that meets nothing reads


def _rgb(cls: int) -> tuple[float, float, float]:
    """Palette colour of a class as matplotlib floats in 0..1."""
    r, g, b = COLOURS[cls]
    return (r / 255.0, g / 255.0, b / 255.0)


# -- panel 1: the road from above ------------------------------------------------------------
def _raster_window(track, window: float | None, centre: tuple[float, float]):
    """The part of the class raster to draw and its extent (x0, x1, y0, y1) [m]."""
    x0, y0, x1, y1 = track.bounds
    raster = track.raster
    if window is None:
        return raster, (x0, x1, y0, y1)
    res = track.spec.resolution
    ny, nx = raster.shape
    cx, cy = centre
    c0 = int(np.clip(math.floor((cx - window - x0) / res) - 1, 0, nx - 1))
    c1 = int(np.clip(math.ceil((cx + window - x0) / res) + 1, c0 + 1, nx))
    r0 = int(np.clip(math.floor((cy - window - y0) / res) - 1, 0, ny - 1))
    r1 = int(np.clip(math.ceil((cy + window - y0) / res) + 1, r0 + 1, ny))
    extent = (x0 + c0 * res, x0 + c1 * res, y0 + r0 * res, y0 + r1 * res)
    return raster[r0:r1, c0:c1], extent


def _road_limits(track, margin: float = ROAD_MARGIN) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) [m]: the road band plus ``margin`` of grass, within the raster."""
    lo = track.points.min(0) - track.half_width - margin
    hi = track.points.max(0) + track.half_width + margin
    bx0, by0, bx1, by1 = track.bounds
    return (max(lo[0], bx0), min(hi[0], bx1), max(lo[1], by0), min(hi[1], by1))


def _footprint_reach(camera) -> float:
    """[m] horizontal distance from the lens to the camera's farthest ground hit."""
    ok = camera.ground_ok
    if not ok.any():
        return 0.0
    d = camera.ground_xy[ok] - camera.mount[None, :2]
    return float(np.hypot(d[:, 0], d[:, 1]).max())


def _draw_camera_wedge(ax, world) -> None:
    """The camera's horizontal field of view on the ground, out to its farthest ground hit."""
    cam = world.camera
    x, y, yaw = world.pose.x, world.pose.y, world.pose.yaw
    lens = cam.lens_world(x, y, yaw)
    half = math.degrees(cam.fov / 2.0)
    heading = math.degrees(yaw)
    ax.add_patch(
        Wedge(
            (lens[0], lens[1]),
            _footprint_reach(cam),
            heading - half,
            heading + half,
            facecolor=WEDGE_COLOUR,
            edgecolor=WEDGE_COLOUR,
            alpha=WEDGE_ALPHA,
            lw=0.8,
            zorder=2,
        )
    )


def _draw_obstacles(ax, obstacles, label: bool) -> None:
    """Red squares of half side ``half_size`` [m] turned by their yaw [rad]."""
    for i, o in enumerate(obstacles):
        h = o.half_size
        c, s = math.cos(o.yaw), math.sin(o.yaw)
        corners = [
            (o.x + c * u - s * v, o.y + s * u + c * v)
            for u, v in ((h, h), (-h, h), (-h, -h), (h, -h))
        ]
        ax.add_patch(
            Polygon(
                corners,
                closed=True,
                facecolor=_rgb(OBSTACLE),
                edgecolor=(0.35, 0, 0),
                lw=0.8,
                zorder=3,
            )
        )
        if label:
            ax.annotate(
                f"{i}",
                (o.x, o.y),
                xytext=(0, 7),
                textcoords="offset points",
                ha="center",
                va="bottom",
                fontsize=7,
                color="white",
                zorder=6,
                annotation_clip=True,
            )


def _draw_robot(ax, pose) -> None:
    """Grey body disc [m] and a heading arrow that starts at the body's rim."""
    x, y, yaw = pose.x, pose.y, pose.yaw
    ax.add_patch(
        Circle((x, y), BODY_RADIUS, facecolor=ROBOT_GREY, edgecolor=ROBOT_EDGE, lw=0.8, zorder=4)
    )
    c, s = math.cos(yaw), math.sin(yaw)
    length = 3.0 * BODY_RADIUS
    ax.add_patch(
        FancyArrow(
            x + c * BODY_RADIUS,
            y + s * BODY_RADIUS,
            c * length,
            s * length,
            width=0.25 * BODY_RADIUS,
            head_width=1.1 * BODY_RADIUS,
            head_length=0.9 * BODY_RADIUS,
            length_includes_head=True,
            facecolor=ROBOT_GREY,
            edgecolor=ROBOT_EDGE,
            lw=0.6,
            zorder=5,
        )
    )


def draw_top_view(ax, world, window: float | None = None):
    """Draw the road from above with the robot, its camera wedge and the obstacles on ``ax``.

    ``window``: half size [m] of a square view centred on the robot (a chase view), or None
    for the whole road. World coordinates [m] are the axes' data coordinates. Returns ``ax``.
    """
    track = world.track
    pose = world.pose
    raster, extent = _raster_window(track, window, (pose.x, pose.y))
    ax.imshow(COLOURS[raster], extent=extent, origin="lower", interpolation="antialiased", zorder=0)
    _draw_camera_wedge(ax, world)
    _draw_obstacles(ax, world.obstacles, label=window is None)
    _draw_robot(ax, pose)
    if window is None:
        x0, x1, y0, y1 = _road_limits(track)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
    else:
        ax.set_xlim(pose.x - window, pose.x + window)
        ax.set_ylim(pose.y - window, pose.y + window)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return ax


# -- panel 2: the camera view ----------------------------------------------------------------
def _region_boxes(camera) -> list[tuple[int, int, int, int]]:
    """(row0, row1, col0, col1) pixel bounds, ends exclusive, of each region MN..RF."""
    ids = np.asarray(camera.region_id).reshape(camera.height, camera.width)
    boxes = []
    for k in range(len(REGIONS)):
        rows, cols = np.nonzero(ids == k)
        if len(rows) == 0:
            boxes.append((0, 0, 0, 0))
        else:
            boxes.append(
                (int(rows.min()), int(rows.max()) + 1, int(cols.min()), int(cols.max()) + 1)
            )
    return boxes


def _grid_lines(camera) -> tuple[list[int], list[int]]:
    """Rows and columns [px] before which the region changes (the grid's lines)."""
    ids = np.asarray(camera.region_id).reshape(camera.height, camera.width)
    rows = [r for r in range(1, camera.height) if np.any(ids[r] != ids[r - 1])]
    cols = [c for c in range(1, camera.width) if np.any(ids[:, c] != ids[:, c - 1])]
    return rows, cols


def _region_index(region) -> int:
    """A region given by index (0..5) or name (``"MN"``)."""
    if isinstance(region, str):
        return REGIONS.index(region.upper())
    return int(region)


def _region_text(name: str, fractions) -> str:
    """Three lines: the region's name and its four class fractions."""
    pairs = zip(STATE_CLASSES, fractions, strict=True)
    parts = [f"{_SHORT[CLASS_NAMES[c]]} {f:.2f}" for c, f in pairs]
    return f"{name}\n{parts[0]}  {parts[1]}\n{parts[2]}  {parts[3]}"


def _label_size(ax, camera) -> float:
    """[pt] font size at which a region's label fits its region's width on the page."""
    ax.apply_aspect()
    width_pt = ax.get_position().width * ax.figure.get_figwidth() * 72.0
    widest = min(c1 - c0 for _, _, c0, c1 in _region_boxes(camera) if c1 > c0) / camera.width
    chars = len(_region_text("MN", np.zeros(4)).split("\n")[-1])
    return float(np.clip(width_pt * widest / (chars * MONO_WIDTH), LABEL_PT[0], LABEL_PT[1]))


def _label_regions(ax, camera, regions, highlight: set[int]) -> None:
    """Far regions labelled above the image, near regions below it (the image stays clean)."""
    h = camera.height
    size = _label_size(ax, camera)
    for k, (r0, r1, c0, c1) in enumerate(_region_boxes(camera)):
        if r1 == r0:
            continue
        top = r0 < camera.near_far_row
        xc = (c0 + c1) / 2.0 - 0.5
        ax.annotate(
            _region_text(REGIONS[k], regions[k]),
            (xc, -0.5 if top else h - 0.5),
            xytext=(0, 3 if top else -3),
            textcoords="offset points",
            ha="center",
            va="bottom" if top else "top",
            fontsize=size,
            family="monospace",
            fontweight="bold" if k in highlight else "normal",
            color=(0.55, 0.4, 0.0) if k in highlight else "black",
            linespacing=1.1,
            annotation_clip=False,
        )


def draw_camera(ax, classes: np.ndarray, camera, regions=None, highlight: Iterable = ()):
    """Draw an (H, W) class map [px] in the palette colours with the six-region grid on ``ax``.

    ``camera``: the world's :class:`~marl_attn.world.camera.CameraModel` (its ``region_id``
    gives the grid). ``regions``: the (6, 4) road/line/obstacle/grass fractions printed by each
    region (None: counted from ``classes``). ``highlight``: regions (indices 0..5 or names
    such as ``"MN"``) outlined in yellow. Pixel (row, col) is at data (col, row). Returns ``ax``.
    """
    classes = np.asarray(classes)
    if regions is None:
        regions = camera.region_fractions(classes)
    hl = {_region_index(r) for r in highlight}
    h, w = classes.shape
    ax.imshow(
        COLOURS[classes],
        origin="upper",
        interpolation="nearest",
        extent=(-0.5, w - 0.5, h - 0.5, -0.5),
    )
    rows, cols = _grid_lines(camera)
    for r in rows:
        ax.axhline(r - 0.5, color=GRID_COLOUR, lw=1.2, ls=(0, (4, 2)))
    for c in cols:
        ax.axvline(c - 0.5, color=GRID_COLOUR, lw=1.2, ls=(0, (4, 2)))
    for k in sorted(hl):
        r0, r1, c0, c1 = _region_boxes(camera)[k]
        ax.add_patch(
            Rectangle(
                (c0 - 0.5, r0 - 0.5),
                c1 - c0,
                r1 - r0,
                fill=False,
                edgecolor=HIGHLIGHT,
                lw=3.0,
                zorder=3,
            )
        )
    _label_regions(ax, camera, np.asarray(regions), hl)
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_xticks([])
    ax.set_yticks([])
    return ax


# -- panel 3: the IR readings ----------------------------------------------------------------
def draw_ir(ax, ir_raw) -> None:
    """Bar chart of the eight raw IR readings ps0..ps7 (0..4095) on a log axis."""
    raw = np.asarray(ir_raw, dtype=float)
    idx = np.arange(len(raw))
    level = np.clip(
        np.log(np.maximum(raw, 1.0) / NOTHING_RAW) / np.log(MAX_RAW / NOTHING_RAW), 0.0, 1.0
    )
    colours = [(0.3 + 0.6 * v, 0.45 - 0.3 * v, 0.75 - 0.6 * v) for v in level]
    ax.bar(
        idx,
        np.maximum(raw, IR_FLOOR) - IR_FLOOR,
        bottom=IR_FLOOR,
        color=colours,
        edgecolor="black",
        lw=0.5,
    )
    for i, v in zip(idx, raw, strict=True):
        ax.annotate(
            f"{v:.0f}",
            (i, max(v, IR_FLOOR)),
            xytext=(0, 2),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=7.5,
        )
    ax.axhline(
        NOTHING_RAW,
        color="grey",
        ls=":",
        lw=1.2,
        label=f"{NOTHING_RAW:.0f}: nothing within {TABLE[-1, 0] * 100:.0f} cm",
    )
    ax.legend(loc="upper right", fontsize=7.5, frameon=False)
    ax.set_yscale("log")
    ax.set_ylim(IR_FLOOR, MAX_RAW * 2.2)
    ax.set_yticks(IR_TICKS, [f"{t:.0f}" for t in IR_TICKS])
    ax.minorticks_off()
    ax.set_xticks(idx, [f"ps{i}\n{SENSORS[i, 2]:+.0f}°" for i in idx], fontsize=8)
    ax.set_xlim(-0.6, len(raw) - 0.4)
    ax.set_ylabel("raw reading (0..4095)")
    ax.set_title("IR proximity sensors", fontsize=10)


# -- the whole picture -------------------------------------------------------------------------
def _title(world, steps: int) -> str:
    t = world.truth
    lane = "off road" if t.lane < 0 else f"lane {t.lane}"
    start = world.scenario.robot.start
    moved = f"   (start s = {start.arc_length:.2f} m, lane {start.lane})" if steps else ""
    return (
        f"{world.scenario.name}: s = {t.arc_length:.2f} m of {world.track.length:.2f} m, "
        f"{lane}, {steps} medium steps{moved}"
    )


def _legend(fig) -> None:
    handles = [
        Patch(facecolor=_rgb(c), edgecolor="black", lw=0.5, label=n)
        for c, n in enumerate(CLASS_NAMES)
    ]
    handles.append(Patch(facecolor=ROBOT_GREY, edgecolor=ROBOT_EDGE, lw=0.5, label="robot"))
    handles.append(Patch(facecolor=WEDGE_COLOUR, alpha=WEDGE_ALPHA + 0.2, label="camera view"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)


def snapshot_figure(world, steps: int = 0) -> Figure:
    """The three-panel figure (top view, camera view, IR) of a world's current state.

    Its axes, in ``fig.axes`` order: top view, camera view, IR readings.
    """
    fig = Figure(figsize=FIGSIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    wpx, hpx = FIGSIZE[0] * DPI, FIGSIZE[1] * DPI
    top, cam, ir = (fig.add_axes((x / wpx, y / hpx, w / wpx, h / hpx)) for x, y, w, h in PANELS)
    draw_top_view(top, world)
    top.set_title("top view", fontsize=10)
    draw_camera(cam, world.sensing.classes, world.camera, regions=world.sensing.regions)
    # The panel's title, above the far regions' labels.
    cam.annotate(
        f"camera view ({world.camera.width} x {world.camera.height} px)",
        (0.5, 1.0),
        xycoords="axes fraction",
        xytext=(0, 37),
        textcoords="offset points",
        ha="center",
        va="bottom",
        fontsize=10,
    )
    draw_ir(ir, world.sensing.ir_raw)
    fig.suptitle(_title(world, steps), fontsize=12)
    _legend(fig)
    return fig


def _save_atomic(fig: Figure, out: Path) -> None:
    """Write the PNG to a temporary file beside ``out``, then move it into place."""
    if out.is_dir():
        raise IsADirectoryError(f"{out} is a directory; give the PNG file to write")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
    try:
        with open(tmp, "xb") as fh:  # a new file, with the umask's permissions
            fig.savefig(fh, format="png", dpi=DPI)
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def snapshot(
    scenario: str | os.PathLike = "paper",
    out: str | os.PathLike = "snapshot.png",
    *,
    seed: int | None = None,
    arc_length: float | None = None,
    lane: int | None = None,
    steps: int = 0,
) -> Path:
    """Draw a scenario's world and write it as one PNG; return the file's path.

    ``scenario``: a bundled name or a YAML path. ``seed`` overrides the scenario's seed;
    ``arc_length`` [m] and ``lane`` put the robot's start there; ``steps`` medium motor
    actions (``steps * control_period`` seconds) are driven before the picture is taken.
    Raises :class:`~marl_attn.scenario.ScenarioError` for an unusable scenario, ValueError
    for negative ``steps``, OSError if the file cannot be written.
    """
    from marl_attn.scenario import FIXED_START, load_scenario
    from marl_attn.world.world import World

    if steps < 0:
        raise ValueError(f"steps must be 0 or more, not {steps}")
    # the scenario's own start pose, not a jittered one
    overrides = dict(FIXED_START)
    if arc_length is not None:
        overrides["robot.start.arc_length"] = arc_length
    if lane is not None:
        overrides["robot.start.lane"] = lane
    sc = load_scenario(scenario, **overrides)
    world = World(sc, seed=seed)
    try:
        medium = MOTOR_ACTIONS.index("medium")
        for _ in range(steps):
            world.step(medium)
        fig = snapshot_figure(world, steps)
        path = Path(out).expanduser()
        _save_atomic(fig, path)
    finally:
        world.close()
    return path
