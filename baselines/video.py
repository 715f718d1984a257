"""MP4 clips of episodes: the env's own `rgb_array` frames, at the env's rate, with a caption.

Used by `baselines.evaluate --video DIR`, `baselines.compare --video DIR` and `baselines.watch`
(where no display exists). The writer is imageio's ffmpeg plugin (`imageio-ffmpeg`, which brings
its own ffmpeg binary; the `video` extra: `pip install -e ".[video]"`); captions are drawn with
Pillow. Nothing here is imported unless a video is asked for.

A clip holds its episodes back to back, each as steps + 1 frames (the state after reset, then
after every step), at fps = 1 / env.dt. The caption names the policy, the episode's seed and its
time, the task's end-effector error, and on a task with a force limit (ArmImpedance-v0) the
step's peak contact force (over its physics substeps, `info["contact_force_peak"]`) against
the limit, in figures and as a bar, with MuJoCo's contact points drawn in the scene (a red disc
where the arm touches, see arm_envs/assets/scene.xml).
A clip is written to a hidden temporary file beside its final name and renamed when complete,
so that a clip under its final name is always whole.
"""

from __future__ import annotations

import contextlib
import os
import re
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

#: The caption's end-effector error, by the first `info` key present (as the evaluator's
#: ERROR_KEYS), with its label.
ERROR_LABELS = (
    ("distance", "distance"),
    ("ee_error", "ee error"),
    ("position_error", "position error"),
)
#: Multisamples of a clip's frames: anti-aliased edges for the people who watch it. The scene
#: renders without (offsamples="0": the fast default of rgb_array and depth_array frames, see
#: arm_envs/assets/scene.xml); a recorder sets this on its env's model before the first frame.
CLIP_SAMPLES = 4
#: What the extra is called, for the error messages.
INSTALL_HINT = 'pip install -e ".[video]" (imageio-ffmpeg)'


class VideoError(ValueError):
    """A video cannot be written (a bad folder, or the writer is missing); the message says
    which and how to fix it."""


def require_writer() -> None:
    """Raise VideoError unless imageio's ffmpeg plugin and its ffmpeg binary are usable."""
    try:
        import imageio_ffmpeg
    except ImportError as error:
        raise VideoError(
            f"recording a video needs imageio-ffmpeg, which is not installed: {INSTALL_HINT}"
        ) from error
    try:
        imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as error:
        raise VideoError(
            f"imageio-ffmpeg finds no ffmpeg binary ({error}): {INSTALL_HINT}"
        ) from error


def check_video_dir(path: str | os.PathLike[str], option: str = "--video") -> Path:
    """The video folder `path`, created if missing and shown to be writable (a file is created
    and removed in it), or a VideoError naming `option`, the folder and the reason. Call it
    before any episode runs. Also checks that the writer is installed."""
    if not isinstance(path, (str, os.PathLike)) or not str(path):
        raise VideoError(f"{option} must be a folder path, got {path!r}")
    folder = Path(path).expanduser()
    if folder.exists() and not folder.is_dir():
        raise VideoError(f"{option} {str(folder)!r} is not a folder (a file of that name exists)")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".write-test-{uuid.uuid4().hex}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as error:
        raise VideoError(
            f"{option}: cannot write videos to {str(folder)!r}: {error.strerror or error}"
        ) from error
    require_writer()
    return folder


def safe_stem(text: str) -> str:
    """`text` as a file name stem: runs of characters other than letters, digits, '.', '_',
    '-' and '+' become one '-' (a kwarg's path, a policy's folder)."""
    stem = re.sub(r"[^A-Za-z0-9._+-]+", "-", text).strip("-.")
    return stem or "clip"


def policy_stem(spec: str) -> str:
    """A policy's name in file names: a classical name as it is, an agent `ALGO:PATH` by its
    folder or file name without `.zip` / `.onnx` (as compare names its trajectory plots)."""
    if ":" not in spec:
        return spec
    name = Path(spec.partition(":")[2]).name
    return name.removesuffix(".zip").removesuffix(".onnx") or spec.partition(":")[0]


def scene_option_flags(env: Any, flags: Mapping[int, bool]) -> bool:
    """Set MuJoCo visualisation flags (`mujoco.mjtVisFlag`) on `env`'s renderer through the
    env's `visual_options` (applied from the next frame). True where it could be done: an env
    without `visual_options` goes without the flags (False) rather than failing."""
    base = env.unwrapped
    current = getattr(base, "visual_options", None)
    if current is None:
        return False
    base.visual_options = {**current, **{int(flag): bool(value) for flag, value in flags.items()}}
    return True


def check_render_settings(env: Any) -> None:
    """Refuse, with a VideoError before the first frame, what would record black frames without
    an error: a non-finite free-camera setting (`default_camera_config`: distance, azimuth,
    elevation, lookat), naming the key. (An ArmEnv refuses one when it is made, and its render
    grows an offscreen buffer shrunk below the frame size back: this covers other envs.)"""
    camera = getattr(env.unwrapped, "default_camera_config", None)
    if isinstance(camera, Mapping):
        for key, value in camera.items():
            try:
                numbers = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                continue  # (not a number: the env's own check names it)
            if not np.all(np.isfinite(numbers)):
                raise VideoError(
                    f"default_camera_config[{key!r}] is {value!r}: a non-finite camera setting "
                    "renders black frames; give finite numbers"
                )


_Closing = TypeVar("_Closing", bound="_ClosedOnExit")


class _ClosedOnExit:
    """A `with` block that closes on success and aborts (drops the clip) on an error."""

    def close(self) -> Any:
        raise NotImplementedError

    def abort(self) -> None:
        raise NotImplementedError

    def __enter__(self: _Closing) -> _Closing:
        return self

    def __exit__(self, kind: Any, value: Any, traceback: Any) -> None:
        if kind is None:
            self.close()
        else:
            self.abort()


class ClipWriter(_ClosedOnExit):
    """One MP4 file written frame by frame: `add(frame)`, then `close()` (the file appears
    under its name) or `abort()` (nothing appears). Frames are (H, W, 3) uint8; odd sizes are
    padded to even (H.264's 4:2:0 needs it) by repeating the last row or column."""

    def __init__(self, path: str | os.PathLike[str], fps: float, quality: float = 7.0) -> None:
        require_writer()
        fps = float(fps)
        if not (np.isfinite(fps) and fps > 0):
            raise VideoError(f"fps must be a positive number, got {fps!r}")
        self.path = Path(path)
        self.fps = fps
        self.quality = quality
        self.frames = 0
        self.size: tuple[int, int] | None = None  # (width, height) as written
        self._temp = self.path.with_name(f".{self.path.stem}.{uuid.uuid4().hex[:8]}.part.mp4")
        self._writer: Any = None

    def add(self, frame: np.ndarray) -> None:
        image = np.asarray(frame)
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise VideoError(
                f"a frame must be (H, W, 3) uint8 (an rgb_array render), got {image.shape} "
                f"{image.dtype}"
            )
        height, width = image.shape[:2]
        pad_rows, pad_cols = height % 2, width % 2
        if pad_rows or pad_cols:
            image = np.pad(image, ((0, pad_rows), (0, pad_cols), (0, 0)), mode="edge")
        size = (image.shape[1], image.shape[0])
        if self._writer is None:
            import imageio.v2 as imageio

            self.size = size
            self._writer = imageio.get_writer(
                self._temp,
                format="FFMPEG",
                mode="I",
                fps=self.fps,
                codec="libx264",
                pixelformat="yuv420p",
                quality=self.quality,
                macro_block_size=1,  # the size as it is (made even above), never rescaled
                ffmpeg_log_level="error",
                output_params=["-movflags", "+faststart"],
            )
        elif size != self.size:
            raise VideoError(f"frame size changed from {self.size} to {size} within one clip")
        self._writer.append_data(np.ascontiguousarray(image))
        self.frames += 1

    def close(self) -> Path:
        """Finish the file and move it to its name; VideoError if no frame was added."""
        if self._writer is None:
            raise VideoError(f"no frames for {self.path}")
        try:
            self._writer.close()
            self._writer = None
            os.replace(self._temp, self.path)
        except BaseException:
            self.abort()
            raise
        return self.path

    def abort(self) -> None:
        """Drop the clip: the temporary file goes, nothing appears under the name."""
        if self._writer is not None:
            with contextlib.suppress(Exception):  # the clip is dropped anyway
                self._writer.close()
            self._writer = None
        self._temp.unlink(missing_ok=True)


class EpisodeRecorder(_ClosedOnExit):
    """Records episodes of one env into one clip: `start_episode(seed)`, then `frame(info)`
    after reset and after every step (the env's `render()`, captioned), then `close()`.

    The env must have render_mode "rgb_array". `label` heads the caption (the policy's name).
    `contacts`: draw MuJoCo's contact points (None: where the task has a force limit).
    `samples`: the offscreen multisamples for the clip (`model.vis.quality.offsamples`, set on
    the env's model; it acts where the env has drawn no frame yet); None leaves the model's.

    (Not MuJoCo's contact-force arrows: they start at the contact and point along the force on
    the tool, up into the tool plate and the wrist, which hide them; and the env's data holds
    the final state's constraint forces only where the task measures them.)"""

    def __init__(
        self,
        env: Any,
        path: str | os.PathLike[str],
        label: str = "",
        contacts: bool | None = None,
        caption: bool = True,
        samples: int | None = CLIP_SAMPLES,
    ) -> None:
        base = env.unwrapped
        if getattr(base, "render_mode", None) != "rgb_array":
            raise VideoError(
                "recording needs an env made with render_mode='rgb_array', "
                f"got {getattr(base, 'render_mode', None)!r}"
            )
        check_render_settings(env)
        if samples is not None:
            base.model.vis.quality.offsamples = int(samples)
        self.env = env
        self.base = base
        self.label = label
        self.caption = caption
        self.dt = float(base.dt)
        limit = getattr(getattr(base, "task", None), "force_limit", None)
        self.force_limit = None if limit is None else float(limit)
        self.contacts = self.force_limit is not None if contacts is None else bool(contacts)
        self.writer = ClipWriter(path, fps=1.0 / self.dt)
        self.episodes = 0
        self._seed: int | None = None
        self._step = 0
        self._prepared = False
        self._font: Any = None

    @property
    def path(self) -> Path:
        return self.writer.path

    @property
    def frames(self) -> int:
        return self.writer.frames

    def start_episode(self, seed: int | None = None) -> None:
        self.episodes += 1
        self._seed = seed
        self._step = 0

    def frame(self, info: Mapping[str, Any] | None = None) -> None:
        """Render the env's current state and append it (captioned with `info`, the last
        step's, None right after reset)."""
        if not self._prepared:
            self._prepared = True
            if self.contacts:
                import mujoco

                scene_option_flags(self.env, {mujoco.mjtVisFlag.mjVIS_CONTACTPOINT: True})
        image = self.env.render()
        size = getattr(self.base, "render_size", None)
        shape = np.shape(image) if image is not None else None
        if size is not None and shape is not None and tuple(shape[:2]) != (size[1], size[0]):
            raise VideoError(
                f"the env rendered a {shape} frame, not its render_size {size} (width, height)"
            )
        if self.caption:
            image = self._captioned(np.asarray(image), info or {})
        self.writer.add(image)
        self._step += 1

    def close(self) -> Path:
        return self.writer.close()

    def abort(self) -> None:
        self.writer.abort()

    # ------------------------------------------------------------------ caption
    def caption_lines(self, info: Mapping[str, Any]) -> list[tuple[str, tuple[int, int, int]]]:
        """The caption's lines and their colours, for the frame after step `self._step`."""
        white, red = (255, 255, 255), (255, 90, 70)
        time = self._step * self.dt
        episode = f"episode {self.episodes}" + (
            f" (seed {self._seed})" if self._seed is not None else ""
        )
        lines = [(self.label, white)] if self.label else []
        lines.append((f"{episode}   t = {time:.2f} s", white))
        for key, name in ERROR_LABELS:
            if key in info:
                lines.append((f"{name} {1000 * float(info[key]):.1f} mm", white))
                break
        if self.force_limit is not None:
            force = float(info.get("contact_force_peak", info.get("contact_force", 0.0)))
            over = force > self.force_limit
            lines.append(
                (
                    f"contact force {force:5.1f} N / {self.force_limit:.0f} N limit"
                    + ("  OVER" if over else ""),
                    red if over else white,
                )
            )
        return lines

    def _captioned(self, image: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        from PIL import Image, ImageDraw

        height, width = image.shape[:2]
        font = self._caption_font(height)
        lines = self.caption_lines(info)
        size = getattr(font, "size", 11)
        line_height = int(size * 1.25) + 1
        margin = max(2, size // 3)
        bar = 3 + margin if self.force_limit is not None else 0  # room for the force bar
        box_height = min(height, margin * 2 + line_height * len(lines) + bar)
        frame = np.array(image, dtype=np.uint8, copy=True)  # never the env's buffer
        frame[:box_height] = (frame[:box_height] * 0.45).astype(np.uint8)  # a dark band
        picture = Image.fromarray(frame)
        draw = ImageDraw.Draw(picture)
        for i, (text, colour) in enumerate(lines):
            draw.text((margin, margin + i * line_height), text, fill=colour, font=font)
        if self.force_limit is not None:  # a bar: the force against the limit
            force = float(info.get("contact_force_peak", info.get("contact_force", 0.0)))
            bar_y = box_height - margin - 3
            full = width - 2 * margin
            filled = int(full * min(force / self.force_limit, 1.0)) if self.force_limit else 0
            draw.rectangle((margin, bar_y, margin + full, bar_y + 2), fill=(90, 90, 90))
            colour = (255, 90, 70) if force > self.force_limit else (255, 200, 60)
            if filled > 0:
                draw.rectangle((margin, bar_y, margin + filled, bar_y + 2), fill=colour)
        return np.asarray(picture)

    def _caption_font(self, height: int) -> Any:
        if self._font is None:
            from PIL import ImageFont

            size = max(9, min(24, height // 30))
            try:
                self._font = ImageFont.load_default(size=size)  # Pillow >= 10.1, with FreeType
            except (TypeError, OSError, AttributeError):
                self._font = ImageFont.load_default()
        return self._font
