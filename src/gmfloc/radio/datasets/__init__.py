"""Real signal-strength data sets as :class:`~gmfloc.radio.logs.RadioLog` s.

Modules: :mod:`.common` (:class:`Dataset`, :func:`load_dataset`, :func:`data_root`, the
registry and the shared file reading), one per data set: :mod:`.kolakowski`,
:mod:`.danis`, :mod:`.powder`.

Three public data sets of *measured* signal strength with surveyed radio positions, turned
into the one generic form every gmfloc tool reads (:mod:`gmfloc.radio.logs`)::

    from gmfloc.radio.datasets import DATASETS, load_dataset

    ds = load_dataset("kolakowski-ble-flat")      # from data_root() by default
    ds.runs(), ds.sources()                       # ['test_robot', 'calibration'], ['anchor1', …]
    tr = ds.track("test_robot", "anchor3")        # a Track: t (s), xy (m), snr (dBm)
    ds.tracks_of("anchor3")                       # every track hearing it (joint fusion)
    ds.log                                        # the whole data set as one RadioLog

**One robot per (run, source).** Every "robot" id is ``"<run>/<source>"``: the path of the
moving platform during one run, with the readings of one radio at a fixed, surveyed position;
``log.meta["assignment"][robot]`` is that source and ``log.meta["sources"][source]`` its
position ``[x, y]`` (m). Two of the data sets have a moving *transmitter* heard by fixed
*receivers*; path loss is reciprocal, so each fixed receiver is a source to localise and the
transmitter's track is the robot path. (In the Kolakowski set the tag on the robot is heard by
six anchors — the same arrangement.)

Per track, rows are sorted by time; ``t`` is in seconds from the data set's first time stamp
(``ds.frame["t0"]``, Unix s), ``xy`` is the moving platform's position (m, the data set's
local frame, see ``ds.frame``) and ``snr`` the received signal strength (dBm, or uncalibrated
relative dB for POWDER) with NaN where there is no reading. Invalid readings — a sentinel, a
non-finite value or one outside :data:`RSS_RANGE` — are never used: they become NaN and are
counted by reason in ``ds.dropped``.

=======================  =======  ==========================  =========================
name                     sources  runs                        frame (m)
=======================  =======  ==========================  =========================
``kolakowski-ble-flat``  6        test_robot, calibration     LiDAR-SLAM map of a flat
``danis-ble-tracks``     12       three tracks                AR-annotated room
``powder-frs-walking``   29       walking, november_walking   transverse Mercator, campus
=======================  =======  ==========================  =========================

The folder holding the data (one sub-folder per data set, files unchanged from their
publishers) is :func:`data_root`: the environment variable ``GMFLOC_REAL_DATA``, else the
data folder beside the repository (``shared/data/real`` in the repository's parent folder).
A missing folder, a missing column or a truncated or
malformed file is a :class:`~gmfloc.radio.logs.LogFormatError` naming the file, the line and the
problem. Cite each data set as given by :attr:`Dataset.citation` wherever results on it are
shown, and keep its licence (:attr:`Dataset.licence`).
"""

from __future__ import annotations

# the data set modules register their loaders on import: DATASETS keeps this order
# isort: off
from gmfloc.radio.datasets import kolakowski  # noqa: F401
from gmfloc.radio.datasets import danis  # noqa: F401
from gmfloc.radio.datasets import powder  # noqa: F401
# isort: on
from gmfloc.radio.datasets.common import (
    EARTH_RADIUS_M,
    ENV_VAR,
    RSS_RANGE,
    Dataset,
    data_root,
    load_dataset,
    lonlat_to_local,
    registered,
    robot_id,
)

__all__ = [
    "DATASETS",
    "EARTH_RADIUS_M",
    "ENV_VAR",
    "RSS_RANGE",
    "Dataset",
    "data_root",
    "load_dataset",
    "lonlat_to_local",
    "robot_id",
]

#: names of the data sets :func:`load_dataset` knows
DATASETS: tuple[str, ...] = registered()
