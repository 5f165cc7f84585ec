"""The world in numbers: kinematics, both drive modes, both renderers, regions, IR sensors,
collisions, ground truth, isolation of worlds in one process, errors and determinism.

Numbers are from reference/epuck.md: wheel radius 0.020 m, axle 0.052 m, 6.28 rad/s at most
(0.1256 m/s), body radius 0.037 m, the IR table (0.010 m -> 1465.73, 0.070 m -> 67.19).
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
from world_helpers import (
    STRAIGHT_START,
    TOUCH,
    hold,
    make_scenario,
    obstacle_ahead,
    place_robot,
    put_obstacle,
    road_poses,
    stadium,
    to_world,
    wrap,
)

from marl_attn.world import epuck
from marl_attn.world.camera import AnalyticRenderer
from marl_attn.world.ir import SENSORS, TABLE, lookup
from marl_attn.world.palette import GRASS, LINE, OBSTACLE, ROAD, STATE_CLASSES
from marl_attn.world.world import World

R, B = epuck.WHEEL_RADIUS, epuck.AXLE
FAST, LEFT, RIGHT, MEDIUM, SLOW = range(5)
IDLE_RAW = float(TABLE[-1, 1])  # 67.19: what a sensor reads with nothing in range
IDLE_SD = float(TABLE[-1, 1] * TABLE[-1, 2])  # its noise sigma, 3.29
REGION = {name: i for i, name in enumerate(("MN", "LN", "RN", "MF", "LF", "RF"))}
COL = {c: i for i, c in enumerate(STATE_CLASSES)}  # class -> column of the region fractions


# -- worlds, built once per module ----------------------------------------------------------
@pytest.fixture(scope="module")
def paper():
    """The paper's scenario as it is: kinematic drive, analytic camera, IR noise on."""
    w = World(make_scenario("paper"))
    yield w
    w.close()


@pytest.fixture(scope="module")
def paper_dynamic():
    w = World(make_scenario("paper", **{"physics.drive": "dynamic"}))
    yield w
    w.close()


@pytest.fixture(scope="module")
def straight():
    """The stadium road, robot on the straight in lane 0, noise off, one obstacle far away."""
    w = World(stadium(**{"robot.ir_noise": False, "obstacles": [{"arc_length": 3.0, "lane": 1}]}))
    yield w
    w.close()


@pytest.fixture(scope="module")
def straight_noisy():
    """As ``straight`` with the IR noise on."""
    w = World(stadium(**{"obstacles": [{"arc_length": 3.0, "lane": 1}]}))
    yield w
    w.close()


def _truth_pose(world) -> epuck.Pose:
    t = world.truth
    return epuck.Pose(t.x, t.y, t.yaw)


# -- 1. kinematics ----------------------------------------------------------------------------
def test_fast_straight_for_one_second_moves_0_1256_m_along_the_heading(paper):
    paper.reset()
    p0 = _truth_pose(paper)
    steps = round(1.0 / paper.dt)
    for _ in range(steps):
        paper.step(FAST)
    t = paper.truth
    dx, dy = t.x - p0.x, t.y - p0.y
    along = dx * math.cos(p0.yaw) + dy * math.sin(p0.yaw)
    across = -dx * math.sin(p0.yaw) + dy * math.cos(p0.yaw)
    assert abs(along - 0.1256) < 1e-9, f"moved {along:.12f} m along the heading in 1 s"
    assert abs(across) < 1e-9, f"moved {across:.3e} m sideways"
    assert abs(wrap(t.yaw - p0.yaw)) < 1e-9, f"heading changed by {t.yaw - p0.yaw:.3e} rad"
    assert t.speed == pytest.approx(0.1256, abs=1e-12), f"truth.speed {t.speed}"


@pytest.mark.parametrize("action, sign", [(LEFT, +1), (RIGHT, -1)])
def test_turns_follow_an_arc_of_the_differential_drive_radius(paper, action, sign):
    paper.reset()
    wl, wr = paper.actions[action]
    radius = (B / 2) * (wl + wr) / (wr - wl)  # signed, + to the left
    rate = R * (wr - wl) / B
    assert math.copysign(1, radius) == sign, f"{action}: radius {radius}"
    p0 = _truth_pose(paper)
    # The arc's centre lies ``radius`` to the left of the start pose (right if negative).
    cx, cy = p0.x - radius * math.sin(p0.yaw), p0.y + radius * math.cos(p0.yaw)
    for k in range(1, 6):
        paper.step(action)
        t = paper.truth
        d = math.hypot(t.x - cx, t.y - cy)
        assert abs(d - abs(radius)) < 1e-9, f"step {k}: {d:.12f} m from the centre, R={radius}"
        turned = wrap(t.yaw - p0.yaw)
        assert abs(turned - rate * k * paper.dt) < 1e-9, f"step {k}: turned {turned:.12f} rad"
    assert sign * turned > 1.0, f"5 steps of action {action} turned {turned:.3f} rad"
    assert abs(abs(radius) - 0.0693333) < 1e-6, f"R = {radius} m for {(wl, wr)}"


# -- 2. kinematic and dynamic drive ---------------------------------------------------------
# Measured (paper start, robot from rest): the dynamic wheels spin up within ~6 physics
# steps and slip meanwhile; a `fast` start turns the robot by about 0.021 rad (either sign,
# depending on the pose), so after 1 s the runs differ by: straight 3.0 mm / 0.021 rad, left
# arc 1.1 mm / 0.025 rad, right arc 2.0 mm / 0.018 rad. Each action change adds a lag of up
# to 0.015 rad; MIXED ends 10.4 mm / 0.042 rad apart (12 random 20-step runs: at most 9.9 mm,
# 0.042 rad). A flipped wheel would end 0.25 m (straight) or 0.08 m and 2.3 rad (arcs) off.
DRIVE_POS_TOL = 0.005  # [m] after 5 control periods
DRIVE_YAW_TOL = 0.035  # [rad] after 5 control periods
DRIVE_POS_TOL_LONG = 0.015  # [m] after 20 control periods
DRIVE_YAW_TOL_LONG = 0.07  # [rad] after 20 control periods
MIXED = [0, 0, 1, 1, 3, 2, 2, 4, 0, 1, 3, 3, 2, 0, 4, 4, 1, 2, 0, 3]


@pytest.mark.parametrize(
    "name, actions, pos_tol, yaw_tol",
    [
        ("straight", [FAST] * 5, DRIVE_POS_TOL, DRIVE_YAW_TOL),
        ("left arc", [LEFT] * 5, DRIVE_POS_TOL, DRIVE_YAW_TOL),
        ("right arc", [RIGHT] * 5, DRIVE_POS_TOL, DRIVE_YAW_TOL),
        ("mixed", MIXED, DRIVE_POS_TOL_LONG, DRIVE_YAW_TOL_LONG),
    ],
)
def test_dynamic_drive_follows_the_kinematic_path(
    paper, paper_dynamic, name, actions, pos_tol, yaw_tol
):
    paper.reset()
    paper_dynamic.reset()
    p0 = _truth_pose(paper)
    worst = (0.0, 0.0)
    for a in actions:
        paper.step(a)
        paper_dynamic.step(a)
        k, d = paper.truth, paper_dynamic.truth
        dpos, dyaw = math.hypot(k.x - d.x, k.y - d.y), abs(wrap(k.yaw - d.yaw))
        worst = (max(worst[0], dpos), max(worst[1], dyaw))
    msg = f"{name}: kinematic vs dynamic differ by {dpos * 1000:.2f} mm, {dyaw:.4f} rad"
    assert dpos < pos_tol, msg
    assert dyaw < yaw_tol, msg
    assert worst[0] < pos_tol and worst[1] < yaw_tol, f"{name}: worst on the way {worst}"
    # The runs really went somewhere (a robot that did not move would pass the above).
    moved = math.hypot(d.x - p0.x, d.y - p0.y)
    turned = wrap(d.yaw - p0.yaw)
    assert moved > 10 * pos_tol, f"{name}: the dynamic robot moved only {moved:.4f} m"
    if name == "left arc":
        assert turned > 1.0, f"left arc turned {turned:.3f} rad"
    if name == "right arc":
        assert turned < -1.0, f"right arc turned {turned:.3f} rad"
    assert not d.collision and not k.collision, f"{name}: unexpected collision"


# -- 3. the two renderers -------------------------------------------------------------------
CAMERA_SCENARIOS = ["paper", "winding", "crowded"]
N_POSES = 200
# Measured: 1 or 2 pixels of the 200 x 2028 differ per scenario (mean 0.999995, min 0.9995).
# Before the ground mesh was spanned over the raster's own extent (scene.build_ground) the
# texture was squeezed by up to one 2.5 mm cell and line edges differed: mean 0.987 paper,
# 0.988 winding, 0.979 crowded, min 0.92. The bars sit well above that.
MEAN_AGREEMENT = 0.995
MIN_AGREEMENT = 0.98  # any single frame


@pytest.mark.parametrize("name", CAMERA_SCENARIOS)
def test_analytic_and_pybullet_renderers_agree(name):
    with World(make_scenario(name, **{"camera.renderer": "pybullet"})) as world:
        assert world.obstacles, f"{name} has no obstacles to look at"
        analytic = AnalyticRenderer(world.camera, world.track)
        boxes = [o.box for o in world.obstacles]
        poses = road_poses(world, N_POSES, np.random.default_rng(11))
        agree, red_both, red_a, red_b, red_and = [], 0, 0, 0, 0
        for q in poses:
            epuck.set_pose(world.client, world.robot, q)
            a = analytic.render(q.x, q.y, q.yaw, boxes)
            b = world.renderer.render(q.x, q.y, q.yaw, boxes)
            assert a.shape == b.shape == (world.camera.height, world.camera.width)
            agree.append(float(np.mean(a == b)))
            ra, rb = a == OBSTACLE, b == OBSTACLE
            red_both += bool(ra.any() and rb.any())
            red_a, red_b = red_a + int(ra.sum()), red_b + int(rb.sum())
            red_and += int((ra & rb).sum())
    mean, low = float(np.mean(agree)), float(np.min(agree))
    iou = red_and / max(1, red_a + red_b - red_and)
    msg = (
        f"{name}: pixel agreement over {N_POSES} poses mean {mean:.6f}, min {low:.4f}; "
        f"obstacle seen by both in {red_both} poses, obstacle-pixel IoU {iou:.3f}"
    )
    print(msg)
    assert mean >= MEAN_AGREEMENT, msg
    assert low >= MIN_AGREEMENT, msg
    assert red_both >= N_POSES // 5, msg
    assert iou >= 0.9, msg


def test_renderers_agree_when_the_robot_touches_an_obstacle():
    over = {"camera.renderer": "pybullet", "obstacles": [{"arc_length": 0.8, "lane": 0}]}
    with World(stadium(**over)) as world:
        while not world.truth.collision and world.steps < 20:
            world.step(FAST)
        t = world.truth
        assert t.collision, "the robot never reached the obstacle"
        q = world.pose
        a = AnalyticRenderer(world.camera, world.track).render(
            q.x, q.y, q.yaw, [o.box for o in world.obstacles]
        )
        b = world.sense().classes
    agree = float(np.mean(a == b))
    assert agree >= MEAN_AGREEMENT, (
        f"blocked at gap {t.nearest_obstacle_gap:.4f} m: agreement {agree:.3f}; obstacle "
        f"pixels analytic {int((a == OBSTACLE).sum())}, pybullet {int((b == OBSTACLE).sum())}"
    )


# -- 4. regions -------------------------------------------------------------------------------
@pytest.fixture(scope="module", params=["analytic", "pybullet"])
def straight_camera(request):
    # the near/far split these numbers were measured with (the bundled recipe's is row 2)
    w = World(stadium(**{"camera.renderer": request.param, "camera.near_far_row": 9,
                         "obstacles": [{"arc_length": 3.0, "lane": 1}]}))  # fmt: skip
    yield w
    w.close()


@pytest.mark.parametrize("renderer", ["analytic", "pybullet"])
def test_the_recipes_near_regions_see_a_robot_at_the_passing_distance(renderer):
    """At row 2 (scenarios/paper.yaml) a robot 0.25 to 0.4 m ahead shows in MN as well as MF
    (at row 9 only in the far regions), and one 0.55 m ahead in the far regions only."""
    w = World(stadium(**{"camera.renderer": renderer, "camera.near_far_row": 2,
                         "obstacles": [{"arc_length": 3.0, "lane": 1}]}))  # fmt: skip
    w.reset()
    seen = {}
    for gap in (0.25, 0.4, 0.55):
        obstacle_ahead(w, 0, gap)
        seen[gap] = hold(w).regions[:, COL[OBSTACLE]]
    w.close()
    near = [REGION["MN"], REGION["LN"], REGION["RN"]]
    assert seen[0.25][REGION["MN"]] > 0.05 and seen[0.4][REGION["MN"]] > 0.01, seen
    assert seen[0.25][REGION["MF"]] > 0.5 and seen[0.4][REGION["MF"]] > 0.5, seen
    assert seen[0.55][near].max() == 0 and seen[0.55][REGION["MF"]] > 0.2, seen


def _frac(regions: np.ndarray, region: str, cls: int) -> float:
    return float(regions[REGION[region], COL[cls]])


def test_regions_on_a_straight_in_the_right_lane(straight_camera):
    w = straight_camera
    w.reset()
    t = w.truth
    assert abs(t.curvature_ahead) < 0.2 and t.lane == 0, f"not on a straight: {t}"
    reg = w.sense().regions
    shown = np.array2string(reg, precision=3, suppress_small=True)
    assert reg.shape == (6, 4), reg.shape
    assert (reg >= 0).all() and (reg <= 1).all(), f"fractions outside [0, 1]:\n{shown}"
    assert (reg.sum(1) <= 1 + 1e-12).all(), f"fractions sum over 1:\n{shown}"
    for r in ("MN", "MF"):
        assert _frac(reg, r, ROAD) > 0.85, f"{r} is not mostly road:\n{shown}"
    assert _frac(reg, "RN", LINE) + _frac(reg, "RN", GRASS) > 0.03, f"RN:\n{shown}"
    assert _frac(reg, "RF", GRASS) > 0.5, f"RF sees little grass:\n{shown}"
    assert _frac(reg, "RF", LINE) > 0.03, f"RF sees no edge line:\n{shown}"
    assert _frac(reg, "RF", GRASS) > _frac(reg, "MN", GRASS) + 0.5, f"grass RF vs MN:\n{shown}"
    assert _frac(reg, "RF", GRASS) > _frac(reg, "LF", GRASS) + 0.3, f"grass RF vs LF:\n{shown}"
    assert _frac(reg, "RF", GRASS) > _frac(reg, "RN", GRASS), f"grass RF vs RN:\n{shown}"
    assert reg[:, COL[OBSTACLE]].max() == 0, f"an obstacle where there is none:\n{shown}"


def test_regions_see_an_obstacle_far_then_near(straight_camera):
    w = straight_camera
    w.reset()
    obstacle_ahead(w, 0, 0.25)
    far = hold(w)
    gap_far = w.truth.nearest_obstacle_gap
    obstacle_ahead(w, 0, 0.06)
    near = hold(w)
    gap_near = w.truth.nearest_obstacle_gap
    w.reset()
    f = far.regions[:, COL[OBSTACLE]]
    n = near.regions[:, COL[OBSTACLE]]
    assert abs(gap_far - 0.25) < 1e-9 and abs(gap_near - 0.06) < 1e-9, (gap_far, gap_near)
    assert f[REGION["MF"]] > 0.3, f"obstacle 0.25 m ahead: MF obstacle fraction {f}"
    assert f[[REGION["MN"], REGION["LN"], REGION["RN"]]].max() == 0, (
        f"obstacle 0.25 m ahead shows in a near region: {f}"
    )
    assert n[[REGION["MN"], REGION["LN"], REGION["RN"]]].min() > 0.5, (
        f"obstacle 0.06 m ahead: near obstacle fractions {n}"
    )


# -- 5. IR sensors ---------------------------------------------------------------------------
def _along_ray(world, sensor: int, surface: float) -> None:
    """Put obstacle 0 on a sensor's ray, its body ``surface`` metres from the sensor."""
    sx, sy, deg = SENSORS[sensor]
    h = math.radians(deg)
    d = surface + epuck.BODY_RADIUS
    put_obstacle(world, 0, *to_world(world.pose, sx + d * math.cos(h), sy + d * math.sin(h)))


def _distance_of(raw: float) -> float:
    """[m] the distance the table gives a noiseless raw value."""
    return float(np.interp(raw, TABLE[::-1, 1], TABLE[::-1, 0]))


def _front_pair_x(surface: float) -> float:
    """[m] ahead of the axle: the centre of an obstacle on the robot's axis whose body is
    ``surface`` metres along ps0's ray (ps7 is its mirror image within 0.1 deg)."""
    sx, sy, deg = SENSORS[0]
    h = math.radians(deg)
    qx, qy = sx + surface * math.cos(h), sy + surface * math.sin(h)
    return qx + math.sqrt(epuck.BODY_RADIUS**2 - qy**2)


RAY_TOL = 5e-5  # [m] head-on, Bullet's ray test on the body cylinder is off by up to ~40 um


def test_ir_with_nothing_in_range_reads_the_last_table_value(straight, straight_noisy):
    straight.reset()
    raw = straight.sense().ir_raw
    assert np.array_equal(raw, np.full(8, IDLE_RAW)), f"noise off, idle: {raw}"
    straight_noisy.reset()
    vals = np.array([hold(straight_noisy).ir_raw for _ in range(50)])
    assert straight_noisy.truth.nearest_obstacle_gap > 0.5
    dev = np.abs(vals - IDLE_RAW).max()
    assert dev < 5 * IDLE_SD, f"idle readings stray {dev:.2f} from {IDLE_RAW} (sd {IDLE_SD:.2f})"
    mean, sd = vals.mean(), vals.std()
    assert abs(mean - IDLE_RAW) < 4 * IDLE_SD / math.sqrt(vals.size), f"idle mean {mean:.3f}"
    assert 0.8 * IDLE_SD < sd < 1.2 * IDLE_SD, f"idle sd {sd:.3f}, table says {IDLE_SD:.3f}"
    assert np.allclose(straight_noisy.sense().ir, straight_noisy.sense().ir_raw / 4095.0)


@pytest.mark.parametrize("noisy", [False, True])
def test_ir_obstacle_0_02_m_in_front_of_ps0_and_ps7(straight, straight_noisy, noisy):
    w = straight_noisy if noisy else straight
    w.reset()
    put_obstacle(w, 0, *to_world(w.pose, _front_pair_x(0.02), 0.0))
    raw = hold(w).ir_raw
    w.reset()
    shown = np.array2string(raw, precision=2)
    # The table gives 383.84 at 0.02 m; distances to the other robots' bodies are exact.
    assert raw[0] > 300 and raw[7] > 300, f"ps0, ps7 with a body 0.02 m along their rays: {shown}"
    if not noisy:
        assert np.allclose(raw[[0, 7]], 383.84, atol=2.0), (
            f"ps0, ps7 noiseless: {shown}"
        )  # ps7 sits 0.1 deg off the mirror of ps0
    assert raw[0] < 600 and raw[7] < 600, f"ps0, ps7 read as if under 0.015 m: {shown}"
    rear = raw[[3, 4]]
    assert np.abs(rear - IDLE_RAW).max() < (5 * IDLE_SD if noisy else 1e-9), f"rear: {shown}"


def _exact_ray_distance(pose: epuck.Pose, sensor: int, cx: float, cy: float) -> float:
    """[m] along a sensor's ray to the body circle centred at (cx, cy); inf if it misses."""
    sx, sy, deg = SENSORS[sensor]
    px, py = to_world(pose, sx, sy)
    h = pose.yaw + math.radians(deg)
    dx, dy = math.cos(h), math.sin(h)
    ox, oy = px - cx, py - cy
    b = ox * dx + oy * dy
    disc = b * b - (ox * ox + oy * oy - epuck.BODY_RADIUS**2)
    if disc < 0:
        return math.inf
    t = -b - math.sqrt(disc)
    return t if t >= 0 else math.inf


def test_ir_noiseless_reading_matches_the_true_distance_at_any_incidence(straight):
    w = straight
    w.reset()
    rng = np.random.default_rng(0)
    errors = []
    for _ in range(100):
        a, r = rng.uniform(-math.pi, math.pi), rng.uniform(0.075, 0.11)
        cx, cy = to_world(w.pose, r * math.cos(a), r * math.sin(a))
        put_obstacle(w, 0, cx, cy)
        raw = hold(w).ir_raw
        for k in range(8):
            true = _exact_ray_distance(w.pose, k, cx, cy)
            if true < 0.069:
                errors.append(abs(_distance_of(raw[k]) - true))
    w.reset()
    errors = np.array(errors)
    assert errors.max() < 2e-4, (
        f"{len(errors)} hits: distance error of the noiseless readings mean "
        f"{errors.mean() * 1000:.2f} mm, max {errors.max() * 1000:.2f} mm"
    )


@pytest.mark.parametrize("sensor", range(8))
def test_ir_noiseless_reading_follows_the_table(straight, sensor):
    w = straight
    w.reset()
    got = {}
    for surface in (0.010, 0.0125, 0.03, 0.065):
        _along_ray(w, sensor, surface)
        got[surface] = hold(w).ir_raw
    w.reset()
    r = got[0.010][sensor]
    assert abs(r - 1465.73) < 8.0, f"ps{sensor}, body 0.010 m away: {r:.2f} (table 1465.73)"
    for surface, raw in got.items():
        d = _distance_of(raw[sensor])
        assert abs(d - surface) < RAY_TOL, (
            f"ps{sensor}: body {surface} m away reads {raw[sensor]:.2f} = {d:.5f} m"
        )
    # Midway between rows the reading is the mean of the rows (linear interpolation).
    mid = got[0.0125][sensor]
    assert abs(mid - (1465.73 + 601.46) / 2) < 172e3 * RAY_TOL, f"ps{sensor} at 0.0125: {mid}"
    others = np.delete(got[0.065], sensor)
    assert (others == IDLE_RAW).sum() >= 6, f"a far body is seen by other sensors: {got[0.065]}"


def test_ir_lookup_table_exact():
    rows_d, rows_v = TABLE[:, 0], TABLE[:, 1]
    value, frac = lookup(rows_d)
    assert np.array_equal(value, rows_v) and np.array_equal(frac, TABLE[:, 2])
    mid, _ = lookup(np.array([0.0125, 0.065, 0.5, -0.01]))
    assert np.allclose(mid, [1033.595, 85.64, 67.19, 4095.0], atol=1e-9), mid


def test_ir_is_deterministic_per_seed_and_differs_across_seeds():
    scen = stadium(**{"obstacles": [{"arc_length": 3.0, "lane": 1}]})
    runs = {}
    for key, seed in (("a", 4), ("b", 4), ("c", 5)):
        with World(scen, seed=seed) as w:
            obstacle_ahead(w, 0, 0.02)
            runs[key] = np.array([hold(w).ir_raw for _ in range(10)])
    assert np.array_equal(runs["a"], runs["b"]), "same seed, different IR readings"
    differ = np.mean(runs["a"] != runs["c"])
    assert differ == 1.0, f"seeds 4 and 5 give the same reading in {1 - differ:.0%} of cases"


# -- 6. collisions ---------------------------------------------------------------------------
@pytest.mark.parametrize("drive", ["kinematic", "dynamic"])
def test_driving_into_a_static_obstacle_collides_and_does_not_pass(drive):
    ahead = STRAIGHT_START + TOUCH + 0.09
    scen = stadium(**{"physics.drive": drive,
                      "obstacles": [{"arc_length": 3.0, "lane": 1},
                                    {"arc_length": ahead, "lane": 0}]})  # fmt: skip
    with World(scen) as w:
        gap0 = w.truth.nearest_obstacle_gap
        assert w.truth.nearest_obstacle_index == 1 and w.truth.nearest_obstacle_side == "ahead"
        step_len = 0.1256 * w.dt
        expected = math.ceil(gap0 / step_len)  # the first step whose move would overlap
        first, gaps = None, []
        for k in range(1, expected + 12):
            w.step(FAST)
            t = w.truth
            gap = math.hypot(w.obstacles[1].x - t.x, w.obstacles[1].y - t.y) - TOUCH
            gaps.append(gap)
            if t.collision and first is None:
                first = k
                assert t.collided_with == 1, f"collided_with {t.collided_with}"
            if first is None:
                assert t.collided_with == -1, f"step {k}: collided_with {t.collided_with}"
    assert first == expected, (
        f"{drive}: gap {gap0:.4f} m at {step_len:.4f} m a step: collision at step {first}, "
        f"expected {expected}"
    )
    assert min(gaps) > -0.005, f"{drive}: gap went down to {min(gaps):.5f} m"
    assert min(gaps) < 0.03, f"{drive}: never came close, gaps {np.round(gaps, 4)}"


# -- 7. ground truth -------------------------------------------------------------------------
def test_start_truth(paper):
    paper.reset()
    t = paper.truth
    lw = paper.scenario.track.lane_width
    assert t.lane == 0, f"lane {t.lane}"
    assert abs(t.lateral + lw / 2) < 1e-6, f"lateral {t.lateral} (want {-lw / 2})"
    assert t.footprint_on_road == 1.0, f"footprint {t.footprint_on_road}"
    assert abs(t.heading_error) < 0.01, f"heading error {t.heading_error}"
    assert t.arc_length == pytest.approx(0.0, abs=1e-6) and t.laps == 0.0 and t.steps == 0
    assert not t.collision and t.collided_with == -1


def test_start_jitter_moves_the_start_pose_within_its_bounds_per_seed():
    jitter = {"robot.start.jitter.arc_length": 0.4, "robot.start.jitter.lateral": 0.02,
              "robot.start.jitter.heading": 0.1}  # fmt: skip
    w = World(make_scenario("paper", **jitter))
    lw = w.scenario.track.lane_width
    starts = []
    for seed in range(12):
        w.reset(seed)
        t = w.truth
        s = t.arc_length if t.arc_length < 1.0 else t.arc_length - w.track.length
        assert -0.4 - 1e-6 <= s <= 0.4 + 1e-6, f"seed {seed}: start at arc {s:+.3f} m"
        assert abs(t.lateral + lw / 2) <= 0.02 + 1e-6, f"seed {seed}: lateral {t.lateral:+.4f}"
        assert abs(t.heading_error) <= 0.1 + 0.01, f"seed {seed}: heading {t.heading_error:+.3f}"
        starts.append((s, t.lateral, t.heading_error))
    assert len({round(a, 6) for a, _, _ in starts}) == 12, "every seed starts elsewhere"
    spread = np.ptp(np.array(starts), axis=0)
    assert spread[0] > 0.4 and spread[1] > 0.015 and spread[2] > 0.08, f"spread {spread}"
    w.reset(3)
    again = (w.truth.arc_length, w.truth.lateral)
    w.reset(3)
    assert (w.truth.arc_length, w.truth.lateral) == again, "the same seed, the same start"
    w.close()


HW = 0.11  # [m] half the road's width (two 0.11 m lanes)


@pytest.mark.parametrize(
    "lateral, lanes, foot_lo, foot_hi",
    [
        (-0.055, {0}, 1.0, 1.0),  # right lane centre
        (0.055, {1}, 1.0, 1.0),  # left lane centre
        (-HW, {0, -1}, 0.4, 0.6),  # centred on the right edge: half over it
        (HW, {1, -1}, 0.4, 0.6),
        (-HW - 0.2, {-1}, 0.0, 0.0),  # 0.2 m off the road
        (HW + 0.2, {-1}, 0.0, 0.0),
    ],
)
def test_lane_and_footprint_across_the_road(straight, lateral, lanes, foot_lo, foot_hi):
    w = straight
    w.reset()
    assert w.track.half_width == HW
    x, y, h = w.track.pose_at(STRAIGHT_START, lateral)
    place_robot(w, epuck.Pose(x, y, h))
    t = w.truth
    w.reset()
    assert abs(t.lateral - lateral) < 1e-6, f"lateral {t.lateral} placed at {lateral}"
    assert foot_lo - 1e-9 <= t.footprint_on_road <= foot_hi + 1e-9, (
        f"lateral {lateral}: footprint on road {t.footprint_on_road:.3f}"
    )
    assert t.lane in lanes, f"lateral {lateral}: lane {t.lane}, expected one of {lanes}"


def _pure_pursuit(world, lateral: float, lookahead: float = 0.08, speed: float = 0.1):
    """(left, right) wheel speeds that steer towards the lane point ``lookahead`` ahead."""
    t = world.truth
    gx, gy, _ = world.track.pose_at(t.arc_length + lookahead, lateral)
    dx, dy = gx - t.x, gy - t.y
    alpha = math.atan2(dy, dx) - t.yaw
    omega = speed * 2 * math.sin(alpha) / math.hypot(dx, dy)
    wl, wr = (speed - omega * B / 2) / R, (speed + omega * B / 2) / R
    scale = max(1.0, abs(wl) / 6.28, abs(wr) / 6.28)
    return wl / scale, wr / scale


def test_one_lap_with_pure_pursuit():
    with World(make_scenario("paper", obstacles=[])) as w:
        tr = w.track
        lat = tr.lane_offset(0)
        start = _truth_pose(w)
        worst_heading, worst_lat = 0.0, 0.0
        while w.truth.laps < 1.0 and w.steps < 1000:
            w.step_wheels(_pure_pursuit(w, lat))
            t = w.truth
            worst_heading = max(worst_heading, abs(t.heading_error))
            worst_lat = max(worst_lat, abs(t.lateral - lat))
            assert t.lane == 0 and t.footprint_on_road == 1.0, f"left the lane at step {w.steps}"
        t = w.truth
        # The right lane of a counter-clockwise loop is longer: L - lateral * 2 pi.
        lane_length = tr.length - lat * 2 * math.pi
        expected = lane_length / (0.1 * w.dt)
        back = math.hypot(t.x - start.x, t.y - start.y)
    msg = (
        f"lap in {w.steps} steps (lane {lane_length:.3f} m -> {expected:.1f}), laps {t.laps:.4f}, "
        f"back {back * 1000:.1f} mm from the start, worst heading error {worst_heading:.4f} rad, "
        f"worst lateral error {worst_lat * 1000:.1f} mm"
    )
    print(msg)
    step_laps = 0.1 * w.dt / tr.length  # about what one step adds
    assert 1.0 <= t.laps < 1.0 + 1.5 * step_laps, msg
    assert abs(w.steps - expected) < 0.01 * expected, msg
    assert back < 0.02, msg
    assert worst_heading < 0.1, msg
    assert worst_lat < 0.01, msg


def test_moving_obstacles_advance_speed_times_dt():
    speeds = (0.05, 0.13)
    over = {"obstacles[0].speed": speeds[0], "obstacles[1].speed": speeds[1]}
    with World(make_scenario("paper", **over)) as w:
        tr = w.track
        s0 = [o.arc_length for o in w.obstacles]
        for k in range(1, 11):
            w.step(SLOW)
            for i, o in enumerate(w.obstacles):
                ds = (o.arc_length - s0[i]) % tr.length
                assert abs(ds - speeds[i] * w.dt * k) < 1e-9, f"obstacle {i} step {k}: {ds}"
                x, y, _ = tr.pose_at(o.arc_length, o.lateral)
                pos, _ = w.client.getBasePositionAndOrientation(w.obstacle_ids[i])
                assert math.hypot(pos[0] - x, pos[1] - y) < 1e-9, f"body {i} at {pos}"
                lane = w.scenario.obstacles[i].lane
                assert abs(o.lateral - tr.lane_offset(lane)) < 1e-12, f"{i} left its lane"
        w.reset()
        assert [o.arc_length for o in w.obstacles] == s0, "reset did not bring them back"


# -- 8. isolation and lifetime ---------------------------------------------------------------
def _record(world) -> tuple:
    s = world.sense()
    return world.truth, s.regions.copy(), s.ir_raw.copy(), s.classes.copy()


def _same(a: tuple, b: tuple) -> bool:
    return a[0] == b[0] and all(np.array_equal(x, y) for x, y in zip(a[1:], b[1:], strict=True))


def test_two_worlds_stepping_alternately_match_each_alone():
    scen = make_scenario("paper", **{"physics.drive": "dynamic", "camera.renderer": "pybullet",
                                     "robot.start.arc_length": 1.2})  # fmt: skip
    rng = np.random.default_rng(2)
    seqs = {"a": rng.integers(0, 5, 30), "b": rng.integers(0, 5, 30)}
    together = {"a": [], "b": []}
    wa, wb = World(scen, seed=3), World(scen, seed=3)
    try:
        for k in range(30):
            wa.step(int(seqs["a"][k]))
            together["a"].append(_record(wa))
            wb.step(int(seqs["b"][k]))
            together["b"].append(_record(wb))
    finally:
        wa.close()
        wb.close()
    for key in ("a", "b"):
        with World(scen, seed=3) as w:
            alone = []
            for a in seqs[key]:
                w.step(int(a))
                alone.append(_record(w))
        pairs = zip(together[key], alone, strict=True)
        bad = [k for k, (x, y) in enumerate(pairs) if not _same(x, y)]
        assert not bad, f"world {key}: alternating differs from alone at steps {bad}"
    pairs = zip(together["a"], together["b"], strict=True)
    assert not all(_same(x, y) for x, y in pairs), "the two worlds' runs are identical"


def test_close_disconnects_and_is_idempotent(paper):
    scen = paper.scenario
    w = World(scen)
    cid = w.client._client  # the BulletClient's pybullet client id
    assert p.getConnectionInfo(cid)["isConnected"] == 1
    w.close()
    assert p.getConnectionInfo(cid)["isConnected"] == 0, "still connected after close()"
    with pytest.raises(RuntimeError, match="closed"):
        w.step(FAST)
    with pytest.raises(p.error):
        w.client.getNumBodies()
    w.close()  # a second close does nothing
    with World(scen) as w2:
        cid2 = w2.client._client
        w2.step(FAST)
    assert p.getConnectionInfo(cid2)["isConnected"] == 0, "the with block left it connected"
    paper.reset()
    paper.step(FAST)  # the module's world is untouched by the others' closing


def test_twenty_worlds_do_not_leak_clients():
    scen = make_scenario("paper", obstacles=[])
    ids = []
    for _ in range(20):
        w = World(scen)
        ids.append(w.client._client)
        w.step(FAST)
        w.close()
    live = [i for i in set(ids) if p.getConnectionInfo(i)["isConnected"]]
    assert not live, f"clients still connected: {live}"
    assert len(set(ids)) <= 2, f"client ids not reused: {ids}"


# -- 9. errors -------------------------------------------------------------------------------
@pytest.mark.parametrize("action", [7, 5, -1])
def test_step_rejects_an_unknown_motor_action(paper, action):
    paper.reset()
    with pytest.raises(ValueError, match=r"0\.\.4") as err:
        paper.step(action)
    assert str(action) in str(err.value), str(err.value)
    assert paper.truth.steps == 0, "a rejected step advanced the world"


# -- 10. determinism -------------------------------------------------------------------------
def test_same_seed_same_sensing_other_seed_other_ir():
    scen = make_scenario("paper")
    actions = np.random.default_rng(9).integers(0, 5, 200)
    runs = {}
    for key, seed in (("a", 7), ("b", 7), ("c", 8)):
        with World(scen, seed=seed) as w:
            runs[key] = [(w.step(int(a)), w.truth) for a in actions]
    diff_ab = [k for k, ((sa, ta), (sb, tb)) in enumerate(zip(runs["a"], runs["b"], strict=True))
               if ta != tb or not (np.array_equal(sa.regions, sb.regions)
                                   and np.array_equal(sa.ir_raw, sb.ir_raw)
                                   and np.array_equal(sa.classes, sb.classes))]  # fmt: skip
    assert not diff_ab, f"seed 7 twice differs at steps {diff_ab[:10]}"
    ir_same = sum(np.array_equal(sa.ir_raw, sc.ir_raw) for (sa, _), (sc, _) in
                  zip(runs["a"], runs["c"], strict=True))  # fmt: skip
    assert ir_same == 0, f"seeds 7 and 8 give identical IR in {ir_same} of 200 steps"
    # The camera has no noise: the same actions see the same regions whatever the seed.
    reg_same = all(np.array_equal(sa.regions, sc.regions) for (sa, _), (sc, _) in
                   zip(runs["a"], runs["c"], strict=True))  # fmt: skip
    assert reg_same, "the seed changed what the camera sees"


def test_reset_with_a_seed_replays_the_run(paper):
    actions = np.random.default_rng(10).integers(0, 5, 50)
    runs = []
    for _ in range(2):
        paper.reset(seed=21)
        runs.append([(paper.step(int(a)).ir_raw.copy(), paper.truth) for a in actions])
    assert all(np.array_equal(a[0], b[0]) and a[1] == b[1] for a, b in zip(*runs, strict=True)), (
        "reset(seed) did not replay the same IR readings and truth"
    )


def test_every_ground_truth_field_holds_what_its_name_says(paper):
    """The world builds GroundTruth positionally (for speed): each field checked by name."""
    from marl_attn.world.world import LOOKAHEAD

    paper.reset()
    for a in (FAST, LEFT, FAST, RIGHT, MEDIUM):
        paper.step(a)
    t, tr, pose = paper.truth, paper.track, paper.pose
    proj = tr.project(t.x, t.y)
    dists = [math.hypot(o.x - t.x, o.y - t.y) for o in paper.obstacles]
    near = int(np.argmin(dists))
    assert (t.x, t.y, t.yaw) == (pose.x, pose.y, pose.yaw)
    assert (t.speed, t.turn_rate) == epuck.body_velocity(paper.wheels) == (
        R * sum(paper.actions[MEDIUM]) / 2, 0.0)  # fmt: skip
    assert t.wheels == paper.wheels == paper.actions[MEDIUM]
    assert t.footprint_on_road == 1.0 and (t.collision, t.collided_with) == (False, -1)
    assert (t.arc_length, t.lateral) == pytest.approx((proj.arc_length, proj.lateral))
    assert t.lane == 0 and t.lateral < 0
    assert t.heading_error == pytest.approx(wrap(t.yaw - proj.heading))
    assert t.curvature == proj.curvature
    assert t.curvature_ahead == tr.curvature_ahead(t.arc_length, LOOKAHEAD)
    assert 0.0 < t.laps < 0.1
    assert t.nearest_obstacle_index == near
    assert t.nearest_obstacle_gap == pytest.approx(dists[near] - TOUCH)
    assert t.nearest_obstacle_side in ("left", "ahead", "right", "behind")
    assert isinstance(t.nearest_obstacle_bearing, float)
    assert t.obstacles == tuple((o.arc_length, o.lateral, o.speed) for o in paper.obstacles)
    assert (t.steps, t.time) == (5, pytest.approx(5 * paper.dt))
