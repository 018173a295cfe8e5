"""What the vision node counts and times per frame, as the key/value pairs of its ``/diagnostics`` (no ROS)."""

from __future__ import annotations

from collections import deque
import statistics

from smart_vision.pipeline import FrameResult

#: The stages of a frame whose thread CPU time is kept: the whole frame, taking it (message or slot),
#: the pipeline, building the messages, publishing them.
STAGES = ('frame', 'take', 'pipeline', 'messages', 'publish')
KEEP = 300  # frames the medians are taken over


class FrameStats:
    """Counters and the last ``KEEP`` frames' timings; :meth:`values` gives them as text, for diagnostics."""

    def __init__(self) -> None:
        self.frames = 0
        self.bad_frames = 0
        self.last_error = ''
        self.segmented = 0
        self.modes: dict[str, int] = {}  # frames by how markers were found (tracking, scan, full)
        self.image_ages: deque[float] = deque(maxlen=KEEP)  # capture stamp → image taken here, s
        self.decode_times: deque[float] = deque(maxlen=KEEP)  # JPEG decoding, s
        # CPU time (this thread) per frame and stage, s: the frame's own cost, not the executor's.
        self.cpu: dict[str, deque[float]] = {k: deque(maxlen=KEEP) for k in STAGES}

    def bad(self, error: str) -> None:
        """A frame that could not be used (bad encoding, undecodable, a pipeline error)."""
        self.bad_frames += 1
        self.last_error = error

    def processed(self, result: FrameResult, stages: dict[str, float]) -> None:
        """A frame went through the pipeline; ``stages``: CPU seconds of each of :data:`STAGES`."""
        self.frames += 1
        self.modes[result.mode] = self.modes.get(result.mode, 0) + 1
        self.segmented += result.segmented
        for name, value in stages.items():
            self.cpu[name].append(value)

    def values(self) -> list[tuple[str, str]]:
        """(key, value) pairs of the timings: medians in ms (and the frame's mean, which counts the scans)."""
        out = []
        if self.image_ages:
            out.append(('capture_to_image_taken_ms', _ms(statistics.median(self.image_ages))))
        for name, values in self.cpu.items():
            if values:
                out.append((f'cpu_{name}_ms', _ms(statistics.median(values))))
        if self.cpu['frame']:  # the mean counts the scans and segmentations the median hides
            out.append(('cpu_frame_mean_ms', _ms(statistics.fmean(self.cpu['frame']))))
        out += [(f'frames_{mode}', str(self.modes.get(mode, 0))) for mode in ('tracking', 'scan', 'full')]
        out.append(('frames_segmented', str(self.segmented)))
        if self.decode_times:
            out.append(('jpeg_decode_ms', _ms(statistics.median(self.decode_times))))
        return out


def _ms(seconds: float) -> str:
    return f'{seconds * 1000:.2f}'
