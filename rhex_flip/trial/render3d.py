"""flip_report --render mujoco: a simulated trial's ground truth replayed into the simulator's MuJoCo model.

The model is the simulator's own (sim.mjcf.build_mjcf from config/, planar)
with a light, materials and a checker floor added for the picture only:
render_mjcf() is never loaded by the simulator, whose physics model stays
as it is. Each frame poses it from rhex/ground_truth (COM position and
pitch) and the encoders' hip angles (legs uncompressed) and renders it
offscreen (mujoco.Renderer) from beside the robot, following its COM.

MuJoCo chooses its OpenGL backend once, when it is imported (MUJOCO_GL), so
the rendering runs in a child process, once per backend tried: MUJOCO_GL if
set, then egl, then osmesa. render_bag() says why when none works; a machine
without a GPU gets osmesa from Debian's libosmesa6.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image

from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.trial.bag_io import Trial, load_trial
from rhex_flip.trial.frames import frame_times, held, hip_angles

# rhex_flip.sim imports mujoco, which fixes its OpenGL backend when imported:
# only the child process, started with its MUJOCO_GL, imports them.

GIF = "render_mujoco.gif"
WIDTH, HEIGHT = 320, 240
BACKENDS = ("egl", "osmesa")
NO_GL = 3  # the child's exit status when no OpenGL context could be made

# Added to build_mjcf's model for rendering: a key light, a checker floor, some shine on every part.
_VISUAL = ('<visual><headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1"/>'
           '<quality shadowsize="2048"/></visual>'
           '<asset><texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.85" rgb2="1 1 1" '
           'width="64" height="64"/>'
           '<texture name="checker" type="2d" builtin="checker" width="256" height="256" '
           'rgb1="0.92 0.92 0.88" rgb2="0.72 0.74 0.78"/>'
           '<material name="floor" texture="checker" texrepeat="12 12" texuniform="true"/>'
           '<material name="part" specular="0.5" shininess="0.6"/></asset>'
           '<default><geom material="part"/></default>')
_LIGHT = ('<light name="key" pos="0.5 -1.5 2.5" dir="-0.2 0.5 -1" directional="true" castshadow="true" '
          'diffuse="0.6 0.6 0.6"/>')


def render_mjcf(robot, surface, sim) -> str:
    """build_mjcf's planar model with _VISUAL, _LIGHT and a finite checker floor: for pictures, not physics."""
    from rhex_flip.sim.mjcf import build_mjcf, ground_xml

    xml = build_mjcf(robot, surface, sim.replace(dimension="planar"))
    ground, root = ground_xml(), '<mujoco model="rhex_1_5">'
    if xml.count(ground) != 1 or not xml.startswith(root):
        raise ValueError("build_mjcf's floor or root element is not what render_mjcf expects")
    floor = re.sub(r' rgba="[^"]*"', "", ground).replace('size="0 0 1"', 'size="3 3 0.05" material="floor"')
    xml = xml.replace(ground, _LIGHT + floor)
    return root + _VISUAL + xml[len(root):]


def _poses(trial: Trial, times):
    """(x, z, alpha, hip angles (6,)) per frame time: ground truth and encoders; None without ground truth."""
    position = held(trial, "rhex/ground_truth", "position", times, 3)
    truth = trial.get("rhex/ground_truth")
    if position is None or "pitch" not in truth:
        return None
    alpha = np.interp(times, truth["t"], np.unwrap(truth["pitch"]))
    phi = hip_angles(trial, times)
    return position[:, 0], position[:, 2], alpha, np.zeros((len(times), 6)) if phi is None else phi


def _child(bag: str, gif: str, fps: float, slow: float, namespace: str | None) -> int:
    """Render in this process with the MUJOCO_GL it was started with; prints a JSON line of the result."""
    try:
        import mujoco
        from rhex_flip.sim import physical
        from rhex_flip.sim.sim_params import load_sim_params

        # friction does not show in a replay: any surface will do
        model = mujoco.MjModel.from_xml_string(render_mjcf(load_robot(), load_surface("linoleum"), load_sim_params()))
        data = mujoco.MjData(model)
        renderer = mujoco.Renderer(model, HEIGHT, WIDTH)
        renderer.update_scene(data)
        renderer.render()
    except Exception as exc:  # no GL library, no display, no device: say which and why
        print(f"{type(exc).__name__}: {exc}".strip().splitlines()[-1], file=sys.stderr)
        return NO_GL
    trial = load_trial(bag, namespace)
    poses = _poses(trial, frame_times(trial.duration, fps, slow))
    if poses is None:
        print("the bag has no rhex/ground_truth pose (not a simulated trial)", file=sys.stderr)
        return 2
    mujoco.mj_kinematics(model, data)
    base_z = float(data.body("base_link").xpos[2])  # root slides are 0 here: the base starts at this height
    camera = mujoco.MjvCamera()
    camera.distance, camera.azimuth, camera.elevation = 1.2, 90.0, -10.0
    frames, spent = [], 0.0
    for x, z, alpha, phi in zip(*poses):
        data.joint("root_x").qpos = x
        data.joint("root_z").qpos = z - base_z
        data.joint("root_pitch").qpos = alpha
        for name, angle in zip(physical.HIP_NAMES, phi):
            data.joint(f"hip_{name}").qpos = angle
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)  # the key light's direction
        camera.lookat[:] = (x, 0.0, 0.2)
        started = time.perf_counter()
        renderer.update_scene(data, camera)
        pixels = renderer.render()
        spent += time.perf_counter() - started
        frames.append(Image.fromarray(pixels).convert("P", palette=Image.Palette.ADAPTIVE))
    frames[0].save(gif, save_all=True, append_images=frames[1:], duration=round(1000 / fps), loop=0)
    print(json.dumps({"gif": gif, "frames": len(frames), "frame_ms": round(1000 * spent / len(frames), 2),
                      "gif_bytes": Path(gif).stat().st_size}))
    return 0


def backends() -> list[str]:
    """The MUJOCO_GL values to try: the user's, then BACKENDS."""
    first = [os.environ["MUJOCO_GL"]] if os.environ.get("MUJOCO_GL") else []
    return list(dict.fromkeys(first + list(BACKENDS)))


def render_bag(trial: Trial, out_dir, fps: float, slow: float, namespace: str | None = None, tried=None) -> dict:
    """Render the trial's ground truth to out_dir/GIF, trying each backend (default backends()).

    Returns {"gif", "frames", "frame_ms" (render only), "gif_bytes", "backend", "seconds"},
    or {"skipped": why} when the bag has no ground truth or no backend works.
    """
    if _poses(trial, np.zeros(1)) is None:
        return {"skipped": "3D render skipped: the bag has no rhex/ground_truth pose (only a simulated trial has one)"}
    reasons = []
    for backend in tried or backends():
        env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}  # mujoco sets it per backend
        env["MUJOCO_GL"] = backend
        cmd = [sys.executable, "-m", "rhex_flip.trial.render3d", str(trial.path), str(Path(out_dir) / GIF),
               "--fps", repr(fps), "--slow", repr(slow)] + (["--namespace", namespace] if namespace else [])
        started = time.perf_counter()
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
        why = (done.stderr.strip().splitlines() or [f"exit status {done.returncode}"])[-1]
        if done.returncode == 0:
            result = json.loads(done.stdout.strip().splitlines()[-1])
            return {**result, "backend": backend, "seconds": round(time.perf_counter() - started, 2)}
        if done.returncode != NO_GL:
            return {"skipped": f"3D render failed with MUJOCO_GL={backend}: {why}"}
        reasons.append(f"MUJOCO_GL={backend}: {why}")
    return {"skipped": "3D render skipped: no OpenGL backend for MuJoCo works here (" + "; ".join(reasons)
            + "). Without a GPU, `apt-get install libosmesa6` (Debian) makes MUJOCO_GL=osmesa work."}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="child of render_bag: render BAG's ground truth to GIF")
    p.add_argument("bag")
    p.add_argument("gif")
    p.add_argument("--fps", type=float, required=True)
    p.add_argument("--slow", type=float, required=True)
    p.add_argument("--namespace")
    a = p.parse_args(argv)
    if not (math.isfinite(a.fps) and a.fps > 0 and math.isfinite(a.slow) and a.slow > 0):
        p.error("--fps and --slow must be positive")
    return _child(a.bag, a.gif, a.fps, a.slow, a.namespace)


if __name__ == "__main__":
    raise SystemExit(main())
