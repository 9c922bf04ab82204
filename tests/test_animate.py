"""``aerobat animate`` and :mod:`aerobat.plots.animation`: frame counts, playable files, wings
that move, the geometry of the drawing, and bad input that writes nothing."""

from __future__ import annotations

import itertools

import h5py
import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from aerobat import sim as S
from aerobat.cli import EXIT_BAD_INPUT, app
from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.flight import Trajectory, simulate
from aerobat.planform import plate_properties
from aerobat.plots import animation as A

try:
    import imageio_ffmpeg
except ImportError:  # the optional extra 'anim': the GIF tests still run
    imageio_ffmpeg = None

runner = CliRunner()
T_END_S = 0.1  # one wingbeat
FPS = 20.0
SPEED = 0.25
FRAMES = round(T_END_S / SPEED * FPS)  # the "duration × fps"
GEOMETRY_TOL_M = 1e-12
MOVE_MM = 1.0  # a wing tip moves more than this between frames a tenth of a wingbeat apart


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="aerobat")


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("anim") / "run.h5"
    result = invoke(
        "simulate", "--design", "mimic", "--t-end", str(T_END_S), "--pitch-deg", "33",
        "--out", str(out),
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def clamped():
    """A load-cell run: the body held still, so only the wings move between frames."""
    s = Settings().with_overrides(sim={"t_end_s": T_END_S, "pitch_deg": 33, "clamped": True})
    return simulate("mimic", s)


@pytest.fixture(scope="module")
def shape():
    return A.RobotShape.from_packed(S.pack_model(load_design("mimic"), Settings()))


def gif_frames(path) -> list[np.ndarray]:
    with Image.open(path) as im:
        out = []
        for k in range(im.n_frames):
            im.seek(k)
            out.append(np.asarray(im.convert("RGB")))
    return out


def mp4_frames(path) -> list[np.ndarray]:
    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    return [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen]


def robot_region(frame: np.ndarray) -> np.ndarray:
    """The frame without the overlay text (top) and footer (bottom)."""
    h = frame.shape[0]
    return frame[int(0.2 * h) : int(0.85 * h)]


# ---------------------------------------------------------------------------------------------
# Files


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_animate_writes_a_playable_file_with_duration_times_fps_frames(run_file, tmp_path, suffix):
    if suffix == ".mp4" and imageio_ffmpeg is None:
        pytest.skip("MP4 needs the optional imageio-ffmpeg package (aerobat[anim])")
    out = tmp_path / f"run{suffix}"
    result = invoke(
        "animate", str(run_file), "--out", str(out), "--fps", str(FPS), "--speed", str(SPEED)
    )
    assert result.exit_code == 0, result.output
    frames = mp4_frames(out) if suffix == ".mp4" else gif_frames(out)
    assert len(frames) == FRAMES
    assert frames[0].shape == (A.SIZE_PX[1], A.SIZE_PX[0], 3)
    if suffix == ".mp4":
        n, secs = imageio_ffmpeg.count_frames_and_secs(str(out))
        assert n == FRAMES
        assert secs == pytest.approx(FRAMES / FPS, abs=1.0 / FPS)
    else:
        with Image.open(out) as im:
            assert im.info["duration"] == round(1000 / FPS)
            assert im.info["loop"] == 0
    assert [p.name for p in tmp_path.iterdir()] == [out.name]  # no temporary left


@pytest.mark.parametrize("view", A.VIEWS)
def test_the_wings_move_between_frames_of_a_clamped_flight(clamped, tmp_path, view):
    out = tmp_path / f"{view}.gif"
    clamped.animate(out, fps=FPS, speed=SPEED, view=view, size_px=(320, 240))
    frames = [robot_region(f).astype(int) for f in gif_frames(out)]
    assert len(frames) == FRAMES
    changed = [np.mean(np.any(a != b, axis=-1)) for a, b in itertools.pairwise(frames)]
    assert min(changed) > 1e-3  # every frame differs from the last in the robot's region


def test_the_wing_tips_move_between_frames(clamped, shape):
    times = A.frame_times(clamped["t"], FPS, SPEED)
    idx = A.nearest_samples(clamped["t"], times)
    theta = np.column_stack(
        [
            clamped["theta_shoulder"][:, 0],
            clamped["theta_elbow"][:, 0],
            clamped["theta_shoulder"][:, 1],
            clamped["theta_elbow"][:, 1],
        ]
    )
    tips = np.array([A.wing_pose(shape, theta[i]).bones[:, 2] for i in idx])
    steps_mm = 1e3 * np.linalg.norm(np.diff(tips, axis=0), axis=-1)
    assert steps_mm.min() > MOVE_MM


def test_trajectory_animate_takes_a_window_and_follows(run_file, tmp_path):
    traj = Trajectory.load(run_file)
    seen = []
    out = traj.animate(
        tmp_path / "w.gif",
        fps=FPS,
        speed=SPEED,
        t_start=0.05,
        follow=True,
        forces=True,
        links=True,
        size_px=(320, 240),
        progress=seen.append,
    )
    assert len(gif_frames(out)) == round(0.05 / SPEED * FPS)
    assert seen[-1] == 1.0
    assert np.all(np.diff(seen) > 0)


def test_wingbeat_animation_has_one_frame_per_crank_step_and_cycle(tmp_path):
    out = tmp_path / "wingbeat.gif"
    result = invoke(
        "animate", "--design", "mimic", "--crank-deg-step", "60", "--cycles", "2",
        "--out", str(out), "--size", "320x320",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    frames = gif_frames(out)
    assert len(frames) == 2 * 6
    assert not np.array_equal(frames[0], frames[1])
    assert np.array_equal(frames[0], frames[6])  # the second revolution repeats the first


# ---------------------------------------------------------------------------------------------
# Geometry and timing


def test_frame_count_is_window_over_speed_times_fps():
    t = np.linspace(0.0, 4.0, 4001)
    assert len(A.frame_times(t, 25, 0.25)) == 400
    assert len(A.frame_times(t, 30, 1.0, t_start=1.0, t_end=2.0)) == 30
    times = A.frame_times(t, 10, 0.5, t_end=10.0)  # clipped to the flight
    assert len(times) == 80 and np.allclose(np.diff(times), 0.05)


def test_nearest_samples_picks_the_closest_time():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    assert A.nearest_samples(t, np.array([0.0, 0.4, 0.6, 2.5001, 3.0, 9.0])).tolist() == [
        0, 0, 1, 3, 3, 3,
    ]  # fmt: skip


def test_wings_at_zero_angles_lie_along_their_span_vectors(shape):
    pose = A.wing_pose(shape, np.zeros(4))
    shoulder, elbow, tip = pose.bones[0]
    assert np.allclose(shoulder, shape.p_shoulder_B, atol=GEOMETRY_TOL_M)
    assert np.allclose(elbow, shoulder + shape.l_elbow, atol=GEOMETRY_TOL_M)
    assert np.allclose(tip, elbow + shape.l_tip, atol=GEOMETRY_TOL_M)


def test_the_right_wing_is_the_mirror_image_of_the_left(shape):
    rng = np.random.default_rng(3)
    for _ in range(5):
        ts, te = rng.uniform(-1.5, 1.5, 2)
        pose = A.wing_pose(shape, np.array([ts, te, ts, te]))
        mirror = np.array([1.0, -1.0, 1.0])
        assert np.allclose(pose.bones[1], pose.bones[0] * mirror, atol=GEOMETRY_TOL_M)
        for seg in range(2):
            left, right = pose.membranes[0][seg], pose.membranes[1][seg]
            assert np.allclose(right, left * mirror, atol=GEOMETRY_TOL_M)


def test_a_membrane_keeps_its_shape_and_area_as_the_wing_turns(shape):
    settings = Settings()
    outline = S._outline(settings.planform.outlines_mm(1000 * settings.physical.chord_m)[1])
    area = plate_properties(outline, shape.l_tip).area
    for angles in ([0.0, 0.0, 0.0, 0.0], [0.7, -1.1, 0.7, -1.1]):
        poly = A.wing_pose(shape, np.array(angles)).membranes[0][1]
        # the polygon is planar: its area from the cross products of its edges
        rel = poly - poly[0]
        cross = np.sum(np.cross(rel[1:-1], rel[2:]), axis=0)
        assert 0.5 * np.linalg.norm(cross) == pytest.approx(area, rel=1e-12)


def test_views_are_right_handed_and_orthonormal():
    for view in A.VIEWS:
        basis = A.view_basis(view)
        assert np.allclose(basis @ basis.T, np.eye(3), atol=1e-12)
        assert np.allclose(np.cross(basis[0], basis[1]), basis[2], atol=1e-12)
    side = A.view_basis("side")
    assert np.allclose(side[0], [1, 0, 0]) and np.allclose(side[1], [0, 0, 1])


def test_the_body_outline_is_its_ellipse_seen_from_the_side():
    outline = A.projected_ellipse(np.zeros(2), A.view_basis("side")[:2] @ A._body_outline_B())
    assert outline[:, 0].max() == pytest.approx(A.BODY_HALF_LENGTH_M)
    assert outline[:, 1].max() == pytest.approx(A.BODY_RADIUS_M, rel=1e-2)


def test_an_env_renderer_frame_has_the_asked_size(shape):
    renderer = A.RobotRenderer(shape, view="front", size_px=(320, 240))
    frame = renderer.render(
        A.FrameState(
            t=0.0,
            x_W=np.zeros(3),
            R_WB=np.eye(3),
            theta=np.zeros(4),
            v_W=np.zeros(3),
            pitch=0.0,
            trail_W=np.zeros((1, 3)),
        )
    )
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8


# ---------------------------------------------------------------------------------------------
# Bad input: one line, exit 2, nothing written


def not_a_trajectory(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f["t"] = np.arange(3.0)
    return path


@pytest.mark.parametrize(
    "case",
    ["missing datasets", "not hdf5", "no file", "view", "suffix", "no suffix", "both", "neither",
     "size", "window", "fps"],
)  # fmt: skip
def test_bad_input_is_one_line_exit_2_and_writes_nothing(run_file, tmp_path, case):
    out = tmp_path / "out" / "a.gif"
    text = tmp_path / "notes.h5"
    text.write_text("not hdf5")
    args = {
        "missing datasets": [str(not_a_trajectory(tmp_path)), "--out", str(out)],
        "not hdf5": [str(text), "--out", str(out)],
        "no file": [str(tmp_path / "none.h5"), "--out", str(out)],
        "view": [str(run_file), "--out", str(out), "--view", "iso"],
        "suffix": [str(run_file), "--out", str(out.with_suffix(".avi"))],
        "no suffix": [str(run_file), "--out", str(out.with_suffix(""))],
        "both": [str(run_file), "--design", "mimic", "--out", str(out)],
        "neither": ["--out", str(out)],
        "size": [str(run_file), "--out", str(out), "--size", "100x50"],
        "window": [str(run_file), "--out", str(out), "--t-start", "5"],
        "fps": [str(run_file), "--out", str(out), "--fps", "0"],
    }[case]
    result = invoke("animate", *args)
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert "Traceback" not in result.output
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), result.output
    assert not (tmp_path / "out").exists()


def test_check_animation_path_names_the_formats():
    assert A.check_animation_path("a/b.MP4") == "mp4"
    assert A.check_animation_path("b.gif") == "gif"
    with pytest.raises(A.AnimationError, match=r"\.mp4 or \.gif"):
        A.check_animation_path("b.png")


def test_the_footer_names_the_controller_the_flight_flew():
    from types import SimpleNamespace

    def title(controller):
        settings = Settings().with_overrides(control={"controller": controller})
        traj = SimpleNamespace(settings=settings, design="mimic", ok=True, reason="")
        return A.flight_title(traj)

    assert "open loop" in title("open")
    assert "pitch stabiliser" in title("pitch")
    assert "attitude law" in title("attitude") and "pitch stabiliser" not in title("attitude")
