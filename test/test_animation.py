"""The trial animation (flip_report --animation, on by default in flip_trial) and the MuJoCo replay
(--render mujoco), on a lockstep trial's bag, with and without its ground truth."""
import json
import math
import subprocess
from pathlib import Path

import mujoco
import numpy as np
import pytest
from PIL import Image
from rosbags.rosbag2 import Reader, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from rhex_flip.trial.processes import executable
from rhex_flip.model import kinematics as kin
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim.mjcf import build_mjcf
from rhex_flip.sim.sim_params import load_sim_params
from rhex_flip.trial import animation, frames, render3d, report
from rhex_flip.trial.bag_io import load_trial, suite_typestore

MAX_GIF_BYTES = 3_000_000
TOE_CONTACT = "rhex_flip_msgs/msg/ToeContact"
# A later ToeContact: two new fields, and without rear_toe_stuck, evidence and threshold.
TOE_CONTACT_LATER = "std_msgs/Header header\nbool[3] in_contact\nfloat64[3] toe_speed\nfloat64[3] toe_compression\n"


@pytest.fixture(scope="module")
def trial_bag(tmp_path_factory):
    """`make trial`'s path: flip_trial (one process, lockstep) writes bag, figures and animation together."""
    bag = tmp_path_factory.mktemp("anim") / "linoleum"
    exe = executable("flip_trial")
    done = subprocess.run([str(exe), "--single-process", "--bag", str(bag), "--json"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads(done.stdout.strip().splitlines()[-1])["success"]
    return bag


def copy_bag(src: Path, dst: Path, drop=(), toe_contact=None) -> Path:
    """src's messages into a new bag dst, without the topics in drop; with toe_contact (a message
    definition), rhex/toe_contact re-encoded to it (its fields the two share, new ones zero)."""
    suite = suite_typestore()
    later = get_typestore(Stores.ROS2_JAZZY)
    if toe_contact:
        later.register(get_types_from_msg(toe_contact, TOE_CONTACT))
    with Reader(src) as reader, Writer(dst, version=9) as writer:
        conns = {}
        for c in reader.connections:
            if c.topic in drop:
                continue
            if toe_contact and c.msgtype == TOE_CONTACT:
                text, _ = later.generate_msgdef(TOE_CONTACT, ros_version=2)
                conns[c.id] = writer.add_connection(c.topic, c.msgtype, msgdef=text,
                                                    rihs01=later.hash_rihs01(TOE_CONTACT))
            else:
                conns[c.id] = writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, rihs01=c.digest)
        for c, stamp, raw in reader.messages(connections=[c for c in reader.connections if c.id in conns]):
            if toe_contact and c.msgtype == TOE_CONTACT:
                old = suite.deserialize_cdr(raw, TOE_CONTACT)
                cls = later.types[TOE_CONTACT]
                new = cls(**{f: getattr(old, f) if hasattr(old, f) else np.zeros(3) for f in cls.__dataclass_fields__
                             if not f.startswith("__")})
                raw = later.serialize_cdr(new, TOE_CONTACT)
            writer.write(conns[c.id], stamp, raw)
    return dst


def gif_frames(path: Path) -> tuple[list[np.ndarray], int]:
    """(frames as RGB arrays, total duration [ms]) of a GIF."""
    images, total = [], 0
    with Image.open(path) as im:
        for k in range(im.n_frames):
            im.seek(k)
            total += im.info["duration"]
            images.append(np.asarray(im.convert("RGB")))
    return images, total


def check_animation(gif: Path, duration: float, slow: float = 1.0, size=(512, 400)) -> list[np.ndarray]:
    """One frame per 1/(fps slow) s of the bag, all differing in turn, the view moving; returns the frames."""
    expected = math.floor(duration * animation.FPS * slow + 1e-9) + 1
    images, total_ms = gif_frames(gif)
    # Pillow merges a frame identical to the one before: the count also proves that each one changed.
    assert len(images) == expected
    assert total_ms == expected * round(1000 / animation.FPS)
    assert images[0].shape == (size[1], size[0], 3)
    assert gif.stat().st_size < MAX_GIF_BYTES
    # the sagittal view (the top left) at rest and mid-flip differ over much more than the caption
    view = (slice(40, 260), slice(30, 360))
    moved = np.any(images[0][view] != images[len(images) // 2][view], axis=2).mean()
    assert moved > 0.02, moved
    return images


def test_flip_trial_writes_the_animation_beside_the_bag(trial_bag):
    summary = json.loads((trial_bag / "summary.json").read_text())
    made = summary["animation"]
    assert Path(made["gif"]) == trial_bag / animation.GIF
    assert made["ground_truth"] is True and made["slow"] == 1.0
    duration = load_trial(trial_bag).duration
    assert duration > 2.5  # rest, flip, landing
    images = check_animation(trial_bag / animation.GIF, duration)
    assert made["frames"] == len(images) and made["gif_bytes"] == (trial_bag / animation.GIF).stat().st_size


def test_animation_of_a_bag_without_ground_truth_in_slow_motion(trial_bag, tmp_path, capsys):
    robot_bag = copy_bag(trial_bag, tmp_path / "robot", drop=("/rhex/ground_truth",))
    trial = load_trial(robot_bag)
    assert "rhex/ground_truth" not in trial.series
    out = tmp_path / "report"
    assert report.main([str(robot_bag), "--out", str(out), "--animation", "--slow", "2"]) == 0
    made = json.loads((out / "summary.json").read_text())["animation"]
    assert made["ground_truth"] is False and made["slow"] == 2.0
    check_animation(out / animation.GIF, trial.duration, slow=2.0)
    assert "animation: " in capsys.readouterr().out


def test_animation_reads_a_later_toe_contact_definition(trial_bag, tmp_path):
    """A bag whose ToeContact has fields added and some removed still animates, with what it has."""
    bag = copy_bag(trial_bag, tmp_path / "later", toe_contact=TOE_CONTACT_LATER)
    trial = load_trial(bag)
    contact = trial.get("rhex/toe_contact")
    assert contact["in_contact"].shape == (trial.topics["/rhex/toe_contact"].count, 3)
    assert "rear_toe_stuck" not in contact
    assert np.array_equal(contact["in_contact"], load_trial(trial_bag).get("rhex/toe_contact")["in_contact"])
    made = animation.write_animation(trial, load_robot(), tmp_path / "out")
    check_animation(Path(made["gif"]), trial.duration)


def test_slow_motion_and_frame_rate_set_the_frame_times():
    assert len(frames.frame_times(3.032)) == 76
    assert len(frames.frame_times(3.032, slow=4.0)) == 304
    t = frames.frame_times(1.0, fps=10.0, slow=2.0)
    assert t[-1] == pytest.approx(1.0) and np.diff(t) == pytest.approx(0.05)
    with pytest.raises(ValueError, match="positive"):
        animation.write_animation(None, None, "/nonexistent", slow=0.0)


def test_estimated_body_rests_on_its_tail_corner_then_rolls_over_it():
    p = load_robot()
    for alpha in np.linspace(0.0, 0.5 * math.pi, 7):
        com = frames.estimated_com(p, alpha)
        assert kin.tail_corner(p, alpha, *com) == pytest.approx([0.0, 0.0], abs=1e-12)
    just_over = frames.estimated_com(p, 0.5 * math.pi + 1e-9)
    assert just_over == pytest.approx(frames.estimated_com(p, 0.5 * math.pi), abs=1e-6)  # continuous
    for alpha in (2.0, 2.8, math.pi, 3.3):
        com = frames.estimated_com(p, alpha)
        corners, _, _ = frames.robot_points(p, alpha, com, None)
        assert corners[:, 1].min() == pytest.approx(0.0, abs=1e-12)  # resting, not sunk
    legs_down = kin.hip_angles(math.pi, [0.5 * math.pi] * 3)  # upright on straight legs
    standing = frames.estimated_com(p, math.pi, legs_down, x=0.3)
    assert standing == pytest.approx([0.3, p.l], abs=1e-9)  # hips (on the midline) l above the ground


def test_bag_without_pitch_is_refused_clearly(trial_bag, tmp_path):
    bag = copy_bag(trial_bag, tmp_path / "no_pitch", drop=("/rhex/attitude",))
    summary = report.write_report(bag, tmp_path / "report", animate=True)
    assert "no rhex/attitude pitch" in summary["animation"]["skipped"]
    assert not (tmp_path / "report" / animation.GIF).exists()


def test_render_model_is_the_simulators_with_only_visuals_added():
    robot, surface, sim = load_robot(), load_surface("linoleum"), load_sim_params()
    physics_xml = build_mjcf(robot, surface, sim)
    assert "<light" not in physics_xml and "material" not in physics_xml
    physics = mujoco.MjModel.from_xml_string(physics_xml)
    render = mujoco.MjModel.from_xml_string(render3d.render_mjcf(robot, surface, sim))
    assert render.nlight == 1 and render.nmat == 2 and render.ntex == 2
    for field in ("body_mass", "body_inertia", "body_pos", "jnt_type", "dof_armature", "jnt_stiffness",
                  "actuator_gainprm", "actuator_biasprm", "pair_friction", "pair_solref", "geom_type"):
        assert np.array_equal(getattr(physics, field), getattr(render, field)), field
    assert physics.opt.timestep == render.opt.timestep and physics.nq == render.nq


def test_render_without_a_gl_backend_says_so_and_the_animation_is_still_made(trial_bag, tmp_path, monkeypatch,
                                                                             capsys):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(render3d, "BACKENDS", ("no_such_gl",))
    out = tmp_path / "report"
    assert report.main([str(trial_bag), "--out", str(out), "--render", "mujoco"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    why = summary["render"]["skipped"]
    assert "no OpenGL backend" in why and "MUJOCO_GL=no_such_gl" in why and "libosmesa6" in why
    assert why in capsys.readouterr().err
    assert not (out / render3d.GIF).exists()
    check_animation(out / animation.GIF, load_trial(trial_bag).duration)


def test_render_of_a_bag_without_ground_truth_is_skipped_clearly(trial_bag, tmp_path):
    trial = load_trial(copy_bag(trial_bag, tmp_path / "robot", drop=("/rhex/ground_truth",)))
    assert "no rhex/ground_truth" in render3d.render_bag(trial, tmp_path, animation.FPS, 1.0)["skipped"]


def test_render_mujoco_replays_the_ground_truth(trial_bag, tmp_path):
    trial = load_trial(trial_bag)
    made = render3d.render_bag(trial, tmp_path, animation.FPS, 1.0)
    if "skipped" in made:
        pytest.skip(made["skipped"])
    images, total_ms = gif_frames(tmp_path / render3d.GIF)
    expected = len(frames.frame_times(trial.duration))
    assert made["frames"] == expected
    # identical frames at rest are merged into one longer frame: the duration still holds them all
    assert total_ms == expected * round(1000 / animation.FPS)
    assert images[0].shape == (render3d.HEIGHT, render3d.WIDTH, 3)
    assert np.any(images[0] != images[-1], axis=2).mean() > 0.02  # upside down, then upright
    assert images[0].mean() > 100  # lit: not a black frame
