"""The public access API both dataset readers share (V2X-Seq-SPD, V2X-Sim 2.0): length, iteration, frame
ids, sequences and clips over a reader's paired entries.

A reader sets ``self._entries`` (its entries in dataset order, each with a ``vehicle_frame`` id) and
``self._sequences`` (sequence id -> dataset indices in time order) and implements ``get(index,
load_points)``; :meth:`SequenceAccess._position` turns a (possibly negative) index into a position.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from letvic.data.structures import Clip, CooperativeFrame


class SequenceAccess:
    """Mixin: ``len``, ``[]``, iteration, ``frame_ids``, ``sequences()`` and ``clip()`` over ``get``."""

    _entries: list[Any]
    _sequences: dict[str, list[int]]

    def get(self, index: int, load_points: bool = True) -> CooperativeFrame:  # pragma: no cover - abstract
        raise NotImplementedError

    def _position(self, index: int) -> int:
        """``index`` in ``[-len, len)`` as a position in ``[0, len)``; IndexError outside."""
        if not -len(self) <= index < len(self):
            raise IndexError(f"index {index} out of range for a dataset of {len(self)} frames")
        return index % len(self)

    def __len__(self) -> int:
        return len(self._entries)

    def __getitem__(self, index: int) -> CooperativeFrame:
        return self.get(index)

    def __iter__(self) -> Iterator[CooperativeFrame]:
        for i in range(len(self)):
            yield self.get(i)

    @property
    def frame_ids(self) -> list[str]:
        """Vehicle frame ids in dataset order."""
        return [e.vehicle_frame for e in self._entries]

    def sequences(self) -> dict[str, list[int]]:
        """Sequence id -> dataset indices of its entries in time order."""
        return {k: list(v) for k, v in self._sequences.items()}

    def clip(self, sequence_id: str, start: int = 0, length: int | None = None, load_points: bool = True) -> Clip:
        """Consecutive frames ``start .. start+length-1`` (positions within the sequence) of one sequence."""
        if sequence_id not in self._sequences:
            raise KeyError(f"unknown sequence {sequence_id!r}; this dataset has {sorted(self._sequences)[:10]}...")
        idx = self._sequences[sequence_id]
        length = len(idx) - start if length is None else length
        if start < 0 or length < 0 or start + length > len(idx):
            raise IndexError(f"clip [{start}, {start + length}) is outside sequence {sequence_id} of {len(idx)} frames")
        return Clip(sequence_id, [self.get(i, load_points) for i in idx[start:start + length]])
