"""TEMPORARY stand-ins for the radio model's ``RadioContext`` (the lead removes this
module when the model's own lands): :func:`install` adds ``RadioContext(position,
r_scale)`` to :mod:`gmfloc.models.radio` and makes ``RadioSNR`` accept it (the position's
first two entries are used, ``R`` is multiplied by ``r_scale``) — only where the model
does not have it yet. Use through the ``radio_context`` fixture of the tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gmfloc.models import radio


@dataclass(frozen=True)
class RadioContext:
    position: np.ndarray
    r_scale: float = 1.0


def install(monkeypatch) -> None:
    if hasattr(radio, "RadioContext"):
        return
    cls = radio.RadioSNR
    robot, R = cls._robot, cls.R

    def _robot(self, context):
        if isinstance(context, RadioContext):
            context = np.asarray(context.position, float)[: self.n]
        return robot(self, context)

    def _R(self, k, z, context=None):
        out = R(self, k, z, context)
        return out * context.r_scale if isinstance(context, RadioContext) else out

    monkeypatch.setattr(radio, "RadioContext", RadioContext, raising=False)
    monkeypatch.setattr(cls, "_robot", _robot)
    monkeypatch.setattr(cls, "R", _R)
