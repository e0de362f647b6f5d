"""Videos of episodes for a person to look at: MP4 (H.264, PyAV) or GIF (Pillow).

The file appears only when complete: frames go to a temporary file beside it, renamed on close.
MP4 frames are encoded as they arrive; a GIF is written at close, so it holds its frames in
memory (GIFs are for short clips).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import av
import numpy as np
from PIL import Image

from uniact_adapt.errors import UniactError
from uniact_adapt.robot.urdf import quiet_c_output

SUFFIXES = (".mp4", ".gif")


def tile(images: list[np.ndarray]) -> np.ndarray:
    """Camera images side by side (padded to the tallest), one video frame."""
    height = max(image.shape[0] for image in images)
    padded = [np.pad(image, ((0, height - image.shape[0]), (0, 0), (0, 0))) for image in images]
    return np.concatenate(padded, axis=1)


class VideoWriter:
    """`with VideoWriter(path, fps) as video: video.append(frame)` for (H, W, 3) uint8 frames."""

    def __init__(self, path: Path, fps: float):
        self.path = Path(path)
        if self.path.suffix.lower() not in SUFFIXES:
            raise UniactError(f"video {self.path}: unknown format {self.path.suffix!r}; use a {' or '.join(SUFFIXES)} file")
        self.fps = fps
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.stem}.", suffix=self.path.suffix)
        os.close(fd)
        self._tmp = Path(tmp)
        os.chmod(self._tmp, 0o644)  # mkstemp makes it private; a video is for sharing
        self._gif_frames: list[Image.Image] = []
        self.frames = 0
        self._container = None
        self._stream = None

    def append(self, frame: np.ndarray) -> None:
        frame = np.ascontiguousarray(frame, dtype=np.uint8)
        self.frames += 1
        if self.path.suffix.lower() == ".gif":
            self._gif_frames.append(Image.fromarray(frame))
            return
        # H.264 in yuv420p needs even sizes.
        frame = np.pad(frame, ((0, frame.shape[0] % 2), (0, frame.shape[1] % 2), (0, 0)))
        if self._container is None:
            # libx264 reports its settings and statistics through libav's log, which LeRobot's own
            # encoder (run by `collect`) leaves printing everything to stderr: keep it to errors.
            av.logging.set_level(av.logging.ERROR)
            self._container = av.open(str(self._tmp), mode="w", format="mp4")
            self._stream = self._container.add_stream("libx264", rate=round(self.fps))
            self._stream.height, self._stream.width = frame.shape[:2]
            self._stream.pix_fmt = "yuv420p"
        for packet in self._stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")):
            self._container.mux(packet)

    def close(self) -> None:
        """Finish the file and move it into place (no file when no frame was appended)."""
        if not self.frames:
            self.abort()
            return
        if self._gif_frames:
            first, *rest = self._gif_frames
            first.save(self._tmp, format="GIF", save_all=True, append_images=rest, duration=round(1000 / self.fps), loop=0)
        elif self._container is not None:
            with quiet_c_output():  # libx264 prints its encoding statistics on close
                for packet in self._stream.encode():
                    self._container.mux(packet)
                self._container.close()
        os.replace(self._tmp, self.path)

    def abort(self) -> None:
        """Drop the unfinished file."""
        if self._container is not None:
            with quiet_c_output():
                self._container.close()
        self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
