"""A cooperative dataset seen without its infrastructure side: what the car has when the V2X link is down.

:class:`VehicleOnly` wraps either reader (:data:`letvic.data.formats.CooperativeDataset`) and serves every frame
through :meth:`~letvic.data.structures.CooperativeFrame.vehicle_only` - the vehicle sweep, the cooperative ground
truth and the timestamps as read, no infrastructure sweep, no ``T_veh_from_inf``, latency 0. A LET-VIC model then
runs vehicle-only on every frame (its documented fallback for a missing infrastructure frame); everything else
(``sequences()``, ``stats``, ``root`` ...) is the wrapped reader's. ``letvic track --no-infrastructure`` and
``benchmarks/eval_checkpoints.py --no-infrastructure`` use it.
"""

from __future__ import annotations

from typing import Any

from letvic.data.structures import CooperativeFrame


class VehicleOnly:
    """``dataset`` with every frame's infrastructure sweep removed (see the module docstring)."""

    def __init__(self, dataset: Any) -> None:
        self.dataset = dataset

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, index: int) -> CooperativeFrame:
        return self.dataset[index].vehicle_only()

    def __getattr__(self, name: str) -> Any:  # only for names this class does not define
        if name == "dataset":  # not set yet (e.g. while unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.dataset, name)
