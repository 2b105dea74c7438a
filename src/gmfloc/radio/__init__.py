"""The radio application: localise a hidden radio from a robot's SNR log.

:mod:`.localize` (a track through a filter; priors and the per-filter radio presets),
:mod:`.tracking` (the online :class:`~gmfloc.radio.tracking.Tracker`), :mod:`.logs`
(the CSV/JSON log format and the estimates CSV), :mod:`.rosbag` (ROS bags),
:mod:`.calibrate` (fitting the model to a log), :mod:`.baselines` (the strongest-reading
and batch least-squares references), :mod:`.datasets` (public real logs, one module per
data set), :mod:`.sim` (the building simulator), :mod:`.plots` (maps, statistics and beliefs).
"""
