"""Obstacle blobs tracked from frame to frame with stable ids."""

from __future__ import annotations

from dataclasses import dataclass
import math

from smart_common.records import Obstacle
from smart_vision.obstacles import Blob


@dataclass
class Track:
    """A tracked obstacle: its id, its latest blob and how many frames it has been missing."""

    id: int
    blob: Blob
    missed: int = 0
    age: int = 1

    def obstacle(self) -> Obstacle:
        """The obstacle as the world carries it (the product's one obstacle record)."""
        b = self.blob
        return Obstacle(self.id, b.x, b.y, b.theta, b.size_x, b.size_y, b.area,
                        tuple((float(x), float(y)) for x, y in b.outline.tolist()))


class BlobTracker:
    """Greedy nearest-centre association of blobs to tracks.

    A blob joins the nearest unmatched track whose centre is within
    ``max(gate, 0.5 × the track's larger side)``; unmatched blobs start new
    tracks (ids count up from 1 and are never reused); a track survives
    ``max_missed`` frames without a blob before it is dropped.
    """

    def __init__(self, gate: float = 0.05, max_missed: int = 5) -> None:
        self.gate = gate
        self.max_missed = max_missed
        self._tracks: list[Track] = []
        self._next_id = 1

    @property
    def tracks(self) -> list[Track]:
        return list(self._tracks)

    def update(self, blobs: list[Blob]) -> list[Track]:
        """Associate this frame's blobs; return the tracks seen in this frame, ordered by id."""
        pairs = []
        for ti, track in enumerate(self._tracks):
            limit = max(self.gate, 0.5 * max(track.blob.size_x, track.blob.size_y))
            for bi, blob in enumerate(blobs):
                d = math.hypot(blob.x - track.blob.x, blob.y - track.blob.y)
                if d <= limit:
                    pairs.append((d, ti, bi))
        pairs.sort()
        used_t: set[int] = set()
        used_b: set[int] = set()
        for _, ti, bi in pairs:
            if ti in used_t or bi in used_b:
                continue
            used_t.add(ti)
            used_b.add(bi)
            track = self._tracks[ti]
            track.blob = blobs[bi]
            track.missed = 0
            track.age += 1
        kept = []
        for ti, track in enumerate(self._tracks):
            if ti not in used_t:
                track.missed += 1
            if track.missed <= self.max_missed:
                kept.append(track)
        for bi, blob in enumerate(blobs):
            if bi not in used_b:
                kept.append(Track(self._next_id, blob))
                self._next_id += 1
        self._tracks = kept
        return sorted((t for t in kept if t.missed == 0), key=lambda t: t.id)
