"""flip_report --animation: the trial as a GIF (and an MP4 where ffmpeg is installed), drawn from its bag.

Top, the sagittal view of the planar robot as the robot itself measured it
(frames.Frames): the body box at the estimated pitch resting on its tail
corner, the three leg pairs from the encoders as rigid legs, each pair's
commanded torque as an arc about its hip, the toes the detector takes as
touching filled and its stuck rear toe ringed. Where the bag has ground
truth (simulation) the true pose is a dashed ghost (its legs at the
encoders' angles), with its tail-corner height and its stuck toes marked;
the estimate then takes the true horizontal position, which the robot does
not measure. Below, the pitch with a moving cursor, the thrust phases shaded
as in the report.

Only the artists that move are drawn per frame, over a background drawn once
(blitting): ~10 ms a frame, where a full redraw takes ~60.
"""
from __future__ import annotations

import math
import subprocess
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 - after choosing the backend
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from PIL import Image  # noqa: E402

from rhex_flip.model import kinematics as kin  # noqa: E402
from rhex_flip.model.motor import pair_torque_limits  # noqa: E402
from rhex_flip.model.params import RobotParams  # noqa: E402
from rhex_flip.trial.bag_io import PAIRS, Trial  # noqa: E402
from rhex_flip.trial.frames import FPS, AnimationError, Frames, frame_times, robot_points, sample_frames  # noqa: E402
from rhex_flip.trial.phases import PHASE_NAMES, flip_start, phase_runs, shade_thrusts  # noqa: E402

GIF, MP4 = "animation.gif", "animation.mp4"
PAIR_COLORS = ("tab:red", "tab:green", "tab:blue")
# 512 x 400 px at FPS: a 3 s trial is 76 frames, ~0.4 MB of GIF.
DPI, SIZE = 80, (6.4, 5.0)
__all__ = ["FPS", "GIF", "MP4", "AnimationError", "write_animation"]


def _arc(center, start: float, sweep: float, radius: float) -> np.ndarray:
    a = start + np.linspace(0.0, sweep, 16)
    return np.column_stack((center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)))


def _robot_artists(ax, ghost: bool):
    """(body, legs, toes) of one drawn robot; the ghost is a dashed outline with thin legs, drawn over it."""
    if ghost:
        body = ax.fill([], [], fc="none", ec="0.2", ls="--", lw=1.2, zorder=4)[0]
        legs = [ax.plot([], [], color=c, lw=1.5, alpha=0.45, zorder=4)[0] for c in PAIR_COLORS]
        toes = [ax.plot([], [], "o", color=c, ms=4, alpha=0.45, zorder=4)[0] for c in PAIR_COLORS]
    else:
        body = ax.fill([], [], fc="0.3", ec="k", zorder=3)[0]
        legs = [ax.plot([], [], color=c, lw=3, solid_capstyle="round", zorder=3)[0] for c in PAIR_COLORS]
        toes = [ax.plot([], [], "o", color=c, ms=6, zorder=3)[0] for c in PAIR_COLORS]
    return body, legs, toes


def _place(artists, corners, hips, toes, contact) -> None:
    body, legs, marks = artists
    body.set_xy(corners)
    for i in range(3):
        legs[i].set_data(*(np.array([hips[i], toes[i]]).T if toes is not None else ([], [])))
        marks[i].set_data(*(([toes[i][0]], [toes[i][1]]) if toes is not None else ([], [])))
        marks[i].set_markerfacecolor(PAIR_COLORS[i] if contact is None or contact[i] else "white")


def _legend(truth: bool) -> list:
    h = [Line2D([], [], color=c, lw=3, label=f"{n} legs (encoders)") for n, c in zip(PAIRS, PAIR_COLORS)]
    h += [Line2D([], [], color="0.3", lw=2.5, label="arc: commanded pair\ntorque on the leg,\nhalf turn = stall"),
          Line2D([], [], ls="", marker="o", color="0.3", label="toe in contact\n(detector)"),
          Line2D([], [], ls="", marker="o", ms=9, mfc="none", mec="red", mew=2, label="rear toe stuck\n(detector)")]
    if truth:
        h += [Line2D([], [], color="0.2", ls="--", lw=1.2, label="true pose"),
              Line2D([], [], ls="", marker="x", color="k", label="toe stuck (truth)"),
              Line2D([], [], color="purple", lw=2, label="tail corner height\n(truth)")]
    return h


class Scene:
    """The figure, drawn once; image(k) moves the changing artists to frame k and blits them over it."""

    def __init__(self, trial: Trial, p: RobotParams, f: Frames, slow: float):
        self.p, self.f, self.slow = p, f, slow
        runs = phase_runs(trial)
        self.origin = flip_start(runs) or 0.0
        self.tau_full = float(pair_torque_limits(p, np.zeros(3), p.v_nominal)[1].max())
        self.fig = plt.figure(figsize=SIZE, dpi=DPI)
        grid = self.fig.add_gridspec(2, 2, height_ratios=(3, 1.1), width_ratios=(2.7, 1))
        ax, key, trace = (self.fig.add_subplot(grid[0, 0]), self.fig.add_subplot(grid[0, 1]),
                          self.fig.add_subplot(grid[1, :]))
        self.caption = self.fig.text(0.5, 0.98, "", ha="center", va="top", fontsize=10, family="monospace")
        self._view(ax)
        key.axis("off")
        key.legend(handles=_legend(f.true_alpha is not None), fontsize=6.5, loc="center left", frameon=False)
        self._trace(trace, runs)
        self.fig.tight_layout(rect=(0, 0, 1, 0.95))
        robots = [a for robot in (self.ghost, self.robot) if robot for a in (robot[0], *robot[1], *robot[2])]
        moving = [self.caption, self.cursor, self.tips, self.stuck, self.true_stuck, self.tail_bar, self.tail_text,
                  *self.arcs, *robots]
        self.moving = sorted(moving, key=lambda a: a.get_zorder())
        for artist in self.moving:  # left out of the background, drawn over it per frame
            artist.set_animated(True)
        self.fig.canvas.draw()
        self.background = self.fig.canvas.copy_from_bbox(self.fig.bbox)

    def _view(self, ax) -> None:
        f = self.f
        ax.set_aspect("equal", adjustable="box")
        ax.axhspan(-1.0, 0.0, color="0.85", lw=0)
        ax.axhline(0.0, color="0.4", lw=1)
        points = [np.vstack([q for q in robot_points(self.p, a, com, f.legs(k)) if q is not None])
                  for alpha, coms in ((f.alpha, f.com), (f.true_alpha, f.true_com)) if alpha is not None
                  for k, (a, com) in enumerate(zip(alpha, coms))]
        lo, hi = np.min([q.min(0) for q in points], 0), np.max([q.max(0) for q in points], 0)
        ax.set_xlim(lo[0] - 0.05, hi[0] + 0.05)
        ax.set_ylim(min(lo[1], 0.0) - 0.03, hi[1] + 0.08)
        where = "" if f.true_com is not None else " (tail corner at 0 until it tips over)"
        ax.set_xlabel("x [m]" + where, fontsize=8)
        ax.tick_params(labelsize=7)
        self.ghost = _robot_artists(ax, ghost=True) if f.true_alpha is not None else None
        self.robot = _robot_artists(ax, ghost=False)
        self.arcs = [ax.plot([], [], color=c, lw=2.5, alpha=0.8, zorder=5)[0] for c in PAIR_COLORS]
        self.tips = ax.plot([], [], "k.", ms=5, zorder=5)[0]
        self.stuck = ax.plot([], [], "o", ms=14, mfc="none", mec="red", mew=2, zorder=6)[0]
        self.true_stuck = ax.plot([], [], "kx", ms=8, mew=1.5, zorder=2)[0]
        self.tail_bar = ax.plot([], [], color="purple", lw=2, zorder=2)[0]
        self.tail_text = ax.text(0.02, 0.97, "", transform=ax.transAxes, color="purple", fontsize=7, va="top")

    def _trace(self, trace, runs) -> None:
        f = self.f
        shade_thrusts(trace, runs, self.origin)
        trace.plot(f.times - self.origin, f.alpha, lw=1.2, label="estimate")
        if f.true_alpha is not None:
            trace.plot(f.times - self.origin, f.true_alpha, "--", lw=1.0, color="0.3", label="ground truth")
        self.cursor = trace.axvline(0.0, color="k", lw=1)
        trace.set_xlim(f.times[0] - self.origin, f.times[-1] - self.origin)
        trace.set_ylabel("pitch [rad]", fontsize=8)
        trace.set_xlabel("time since flip start [s]", fontsize=8)
        trace.tick_params(labelsize=7)
        trace.grid(alpha=0.3)
        trace.legend(fontsize=6.5, loc="upper left")

    def _torques(self, k: int, hips, toes) -> None:
        tips = []
        for i, arc in enumerate(self.arcs):
            if self.f.torque is None or toes is None:
                arc.set_data([], [])
                continue
            lead = math.atan2(*(toes[i] - hips[i])[::-1])  # the arc starts along the leg
            sweep = math.pi * float(np.clip(self.f.torque[k, i] / self.tau_full, -1.0, 1.0))
            points = _arc(hips[i], lead, sweep, 0.3 * self.p.l)
            arc.set_data(*points.T)
            tips.append(points[-1])
        self.tips.set_data(*(np.array(tips).T if tips else ([], [])))

    def _truth(self, k: int) -> None:
        f, p = self.f, self.p
        alpha, com = f.true_alpha[k], f.true_com[k]
        corners, hips, toes = robot_points(p, alpha, com, f.legs(k))
        _place(self.ghost, corners, hips, toes, None)
        stuck = f.true_stuck[k].astype(bool) if f.true_stuck is not None and toes is not None else np.zeros(3, bool)
        self.true_stuck.set_data(*(toes[stuck].T if stuck.any() else ([], [])))
        tail = kin.tail_corner(p, alpha, *com)
        self.tail_bar.set_data([tail[0], tail[0]], [0.0, tail[1]])
        self.tail_text.set_text(f"true tail corner {1000 * tail[1]:.0f} mm up")

    def draw(self, k: int) -> None:
        """Move the changing artists to frame k."""
        f = self.f
        corners, hips, toes = robot_points(self.p, f.alpha[k], f.com[k], f.legs(k))
        _place(self.robot, corners, hips, toes, None if f.contact is None else f.contact[k])
        self._torques(k, hips, toes)
        stuck = f.stuck is not None and toes is not None and bool(f.stuck[k])
        self.stuck.set_data(*(([toes[0][0]], [toes[0][1]]) if stuck else ([], [])))
        if self.ghost is not None:
            self._truth(k)
        t = f.times[k] - self.origin
        phase = "-" if f.phase is None else PHASE_NAMES.get(int(f.phase[k]), str(f.phase[k]))
        thrusts = "" if f.thrusts is None else f"  thrusts {int(f.thrusts[k])}"
        slow = f"  ({self.slow:g}x slower)" if self.slow != 1 else ""
        self.caption.set_text(f"t = {t:+6.3f} s  {phase:<10s}{thrusts}{slow}")
        self.cursor.set_xdata([t])

    def image(self, k: int) -> Image.Image:
        """Frame k as a palette image (what a GIF holds)."""
        self.draw(k)
        canvas = self.fig.canvas
        canvas.restore_region(self.background)
        for artist in self.moving:
            self.fig.draw_artist(artist)
        rgb = Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3])
        return rgb.quantize(colors=255, method=Image.Quantize.FASTOCTREE)


def gif_to_mp4(gif: Path, mp4: Path) -> bool:
    """Convert the GIF to an H.264 MP4 with matplotlib's ffmpeg (rcParams animation.ffmpeg_path); False without it."""
    if not animation.writers.is_available("ffmpeg"):
        return False
    subprocess.run([matplotlib.rcParams["animation.ffmpeg_path"], "-y", "-loglevel", "error", "-i", str(gif),
                    "-pix_fmt", "yuv420p", "-movflags", "+faststart", str(mp4)], check=True, timeout=120)
    return True


def write_animation(trial: Trial, robot: RobotParams, out_dir: str | Path, slow: float = 1.0,
                    fps: float = FPS, mp4: bool = True) -> dict:
    """Write GIF (and MP4 when mp4 and ffmpeg is there) into out_dir; returns what was written and its cost."""
    if not slow > 0 or not fps > 0:
        raise ValueError(f"slow = {slow} and fps = {fps} must be positive")
    started = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    frames = sample_frames(trial, robot, frame_times(trial.duration, fps, slow))
    scene = Scene(trial, robot, frames, slow)
    try:
        images = [scene.image(k) for k in range(len(frames.times))]
    finally:
        plt.close(scene.fig)
    gif = out / GIF
    images[0].save(gif, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)
    made_mp4 = mp4 and gif_to_mp4(gif, out / MP4)
    return {"gif": str(gif), "mp4": str(out / MP4) if made_mp4 else None, "frames": len(images), "fps": fps,
            "slow": slow, "ground_truth": frames.true_alpha is not None,
            "render_seconds": round(time.perf_counter() - started, 2), "gif_bytes": gif.stat().st_size}
