"""One episode as an animation: a base controller alone beside a residual policy on it.

:func:`record_comparison` runs two copies of one registered task (``env_id``, e.g.
``RRR3TrackAFCAIL-v0``; a realistic id works the same way) with
``render_mode="rgb_array"``, both reset with the same seed, so they see the same
disturbance and, on a randomized (realistic) id, the same robot: the same draw of masses,
friction, payload, latencies, torque limit and noise levels (checked after the reset): the left robot gets the zero action (the
task's base controller alone), the right one the policy's actions. Every ``every``-th agent
step (and the last) the two env frames (:mod:`rrr3_gym.rendering`, each with the env's own
box of t, e_p, e_phi) are put side by side under a label band: the policy's name and the
RMS position error so far (over the agent steps so far, 100 Hz samples of
``info["tracking_error"]``), or the termination reason once an episode has ended (its robot
then stays in its last frame). The frames are scaled by ``scale`` and written with
``imageio``: a GIF (Pillow) or an MP4 (ffmpeg), by the suffix of ``out``.

A GIF's size grows with the frame count and area: the default (every 5th step, 20 frames
per second of simulated time, played in real time; 0.6 scale, 576 x 319 pixels) writes a
5 s episode in 101 frames and 2.2 MB (``--every 10`` about halves it); an MP4 of the same
frames is a tenth of that.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from rrr3_gym import task_of
from rrr3_gym._validate import is_int, is_real
from rrr3_gym.errors import InvalidInputError

__all__ = ["record_comparison", "LABEL_HEIGHT", "FORMATS"]

LABEL_HEIGHT = 52
"""[px] height of the label band above each env frame (before scaling)."""
FORMATS = (".gif", ".mp4")
"""Accepted suffixes of ``out``."""


def _font(size: int, bold: bool = False):
    """DejaVu Sans from matplotlib's own fonts (always installed with the renderer)."""
    import matplotlib
    from PIL import ImageFont

    name = "DejaVuSans-Bold.ttf" if bold else "DejaVuSans.ttf"
    return ImageFont.truetype(str(Path(matplotlib.get_data_path()) / "fonts" / "ttf" / name), size)


def _labelled(frame: np.ndarray, title: str, line: str, fonts) -> np.ndarray:
    """``frame`` under a white band with ``title`` and ``line``."""
    from PIL import Image, ImageDraw

    height, width = frame.shape[:2]
    canvas = Image.new("RGB", (width, height + LABEL_HEIGHT), "white")
    canvas.paste(Image.fromarray(frame), (0, LABEL_HEIGHT))
    draw = ImageDraw.Draw(canvas)
    draw.text((10, 5), title, fill=(0, 0, 0), font=fonts[0])
    draw.text((10, 28), line, fill=(60, 60, 60), font=fonts[1])
    return np.asarray(canvas)


def _positive_int(name: str, value, allow_none: bool = False) -> int | None:
    if value is None and allow_none:
        return None
    if not is_int(value) or value < 1:
        kind = "a positive int or None" if allow_none else "a positive int"
        raise InvalidInputError(f"{name} must be {kind}, got {value!r}")
    return int(value)


def _episode_draw(core) -> str:
    """Robot 0's episode of ``core`` after its reset, as text: its disturbance's
    coefficients, its plant (the drawn masses, inertias, link lengths) and concrete realism
    (friction, payload, latencies, torque limit, noise levels) and its sensing row (with
    the episode's noise key)."""
    d = core.disturbances[0]
    noise = core._scfg[0].tolist() if core._scfg.shape[0] else None  # holds the noise key
    return repr((core._harmonic[0].tolist() if core._is_harmonic[0] else repr(d),
                 core.episode_params[0], core.episode_realism[0], noise))  # fmt: skip


def record_comparison(out, *, env_id: str = "RRR3TrackAFCAIL-v0", run=None,
                      seed: int = 1000, steps: int | None = None, every: int = 5,
                      scale: float = 0.6, fps: float | None = None) -> dict:  # fmt: skip
    """Write the animation of one episode (module docstring) to ``out``.

    Args:
        out: the file to write, ``.gif`` or ``.mp4`` (its folder is created).
        env_id: a registered task id with a base controller (the policy's base).
        run: run folder of the residual policy (:func:`agents.load_policy`; None: the shipped
            PPO of :func:`agents.policy.pretrained`).
        seed: seed of the episode (both robots).
        steps: agent steps to simulate (None: the id's ``max_episode_steps``, one episode).
        every: keep every this many agent steps as a frame (plus the first and the last).
        scale: factor on the frames' pixel size, in (0, 1].
        fps: frames per second of the animation (None: real time, agent rate / ``every``).

    Returns:
        ``path``, ``frames`` (count), ``shape`` (height, width, 3) of a frame, ``fps``,
        ``bytes`` (file size), ``labels`` (left, right), ``rms_position_error_mm`` (left,
        right; over the agent steps), ``termination_reason`` (left, right), ``episode_draw`` (the episode both robots
        ran, checked equal: :func:`_episode_draw`).
    """
    import gymnasium as gym

    out = Path(out)
    every, steps = _checked(out, every, steps, scale, fps)
    base, run, policy = _policy_on(env_id, run)
    steps = steps or gym.spec(env_id).max_episode_steps
    envs, obs, draw = _twin_envs(env_id, policy, steps, seed)
    labels = (f"{base.upper()} alone",
              f"{base.upper()} + {policy.args.get('algo', 'ppo').upper()} residual ({Path(run).name})")  # fmt: skip
    frames, errors, reasons = _play(envs, obs, policy, labels, steps, every, scale)
    for env in envs:
        env.close()

    fps = fps or envs[0].unwrapped.metadata["render_fps"] / every  # render_fps: the agent rate
    _write(out, frames, fps)
    return {
        "path": str(out),
        "frames": len(frames),
        "shape": frames[0].shape,
        "fps": fps,
        "bytes": out.stat().st_size,
        "labels": labels,
        "rms_position_error_mm": (_rms_mm(errors[0]), _rms_mm(errors[1])),
        "termination_reason": tuple(reasons),
        "episode_draw": draw,
    }


def _checked(out: Path, every, steps, scale, fps) -> tuple[int, int | None]:
    """``(every, steps)`` as ints (``steps`` may be None) once every argument of
    :func:`record_comparison` but the task and the run is checked."""
    if out.suffix.lower() not in FORMATS:
        raise InvalidInputError(f"out must end in one of {list(FORMATS)}, got {str(out)!r}")
    every = _positive_int("every", every)
    steps = _positive_int("steps", steps, allow_none=True)
    if not is_real(scale) or not 0 < scale <= 1:
        raise InvalidInputError(f"scale must be a number in (0, 1], got {scale!r}")
    if fps is not None and (not is_real(fps) or not 0 < fps <= 100):
        raise InvalidInputError(f"fps must be None or a number in (0, 100], got {fps!r}")
    return every, steps


def _policy_on(env_id: str, run):
    """``(base, run, policy)``: the base controller of task ``env_id`` and the residual
    policy of run folder ``run`` (None: the shipped PPO) on it, checked to be a policy for
    that base."""
    from agents.policy import load_policy, pretrained

    base, _ = task_of(env_id)
    if base is None:
        raise InvalidInputError(
            f"env_id must be a task with a base controller (the video shows it alone beside a "
            f"residual on it), got {env_id!r} (torque action)"
        )
    run = pretrained() if run is None else run
    policy = load_policy(run)
    if policy.config.action.controller != base:
        raise InvalidInputError(
            f"run {str(run)!r} is a policy for controller={policy.config.action.controller!r}"
            f"; {env_id} runs {base!r}"
        )
    return base, run, policy


def _twin_envs(env_id: str, policy, steps: int, seed: int):
    """``(envs, obs, draw)``: two rendering envs of task ``env_id`` acting in ``policy``'s
    units, ``steps`` agent steps long, both reset with ``seed``; their first observations
    and the episode both drew (:func:`_episode_draw`, checked equal)."""
    import gymnasium as gym

    from agents.evaluation import in_task, task_config

    # both in the id's task with the policy's action units (zero: the base alone); the
    # plain id takes any configuration (a realistic id's registration sets its own kwargs)
    config = in_task(task_config(env_id), policy.config)
    envs = [gym.make("RRR3Track-v0", render_mode="rgb_array", max_episode_steps=steps,
                     config=config) for _ in range(2)]  # fmt: skip
    obs = [env.reset(seed=seed)[0] for env in envs]
    draws = [_episode_draw(env.unwrapped.core) for env in envs]
    if draws[0] != draws[1]:  # the comparison is only fair on one robot and disturbance
        raise RuntimeError(f"the two envs of seed {seed} drew different episodes: {draws}")
    return envs, obs, draws[0]


def _rms_mm(errors: list[float]) -> float:
    """RMS [mm] of position errors ``errors`` [m] (NaN if there is none yet)."""
    return 1e3 * math.sqrt(np.mean(np.square(errors))) if errors else math.nan


def _play(envs, obs, policy, labels, steps: int, every: int, scale: float):
    """Run the two ``envs`` (first observations ``obs``) for ``steps`` agent steps, the left
    on the zero action, the right on ``policy``'s deterministic actions; an env that ends
    keeps its last frame. Returns the frames (:func:`_frame`, every ``every``-th step and
    the last) and per env its position errors [m] at each agent step and its termination
    reason (None: it ran to the end)."""
    fonts = (_font(17, bold=True), _font(15))
    errors: list[list[float]] = [[], []]
    reasons: list[str | None] = [None, None]
    last = [env.render() for env in envs]
    obs = list(obs)
    frames = []
    for k in range(steps + 1):
        if k % every == 0 or k == steps:
            frames.append(_frame(last, labels, errors, reasons, fonts, scale))
        if k == steps:
            break
        actions = (np.zeros(3, dtype=np.float32), policy.predict(obs[1], deterministic=True)[0])
        for i, env in enumerate(envs):
            if reasons[i] is not None:
                continue  # terminated: it keeps its last frame
            obs[i], _, terminated, _, info = env.step(actions[i])
            errors[i].append(info["tracking_error"])
            last[i] = env.render()
            if terminated:
                reasons[i] = info["termination_reason"]
    return frames, errors, reasons


def _frame(last, labels, errors, reasons, fonts, scale: float) -> np.ndarray:
    """One frame of the animation: the envs' latest frames ``last`` side by side, each under
    its label band (its label, the RMS error so far or how it ended), scaled by ``scale``."""
    from PIL import Image

    halves = []
    for i in range(2):
        line = (f"RMS position error so far: {_rms_mm(errors[i]):.2f} mm" if errors[i]
                else "RMS position error so far: -")  # fmt: skip
        if reasons[i] is not None:
            line = f"ended at step {len(errors[i])}: {reasons[i]}"
        halves.append(_labelled(last[i], labels[i], line, fonts))
    image = Image.fromarray(np.concatenate(halves, axis=1))
    size = (round(image.width * scale), round(image.height * scale))
    return np.asarray(image.resize(size, Image.LANCZOS) if scale != 1 else image)


def _write(out: Path, frames: list[np.ndarray], fps: float) -> None:
    try:
        import imageio.v3 as iio
    except ImportError as exc:
        raise ImportError(f"writing a video needs imageio ({exc}): install the 'tools' extra, "
                          "pip install -c constraints.txt -e '.[tools]'") from exc  # fmt: skip

    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".gif":
        # duration per frame in ms; loop=0: forever
        iio.imwrite(out, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
    else:
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError as exc:
            raise InvalidInputError(
                "out: writing an .mp4 needs imageio-ffmpeg (pip install imageio-ffmpeg); "
                "a .gif needs only Pillow"
            ) from exc
        # libx264 wants even sides: pad by one white pixel where needed
        h, w = frames[0].shape[:2]
        pad = ((0, h % 2), (0, w % 2), (0, 0))
        padded = np.stack([np.pad(f, pad, constant_values=255) for f in frames])
        iio.imwrite(out, padded, extension=".mp4", fps=fps)
