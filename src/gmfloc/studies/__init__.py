"""Studies: Monte Carlo experiments, reports and their figures.

:mod:`.montecarlo` (crash-safe, resumable runs), :mod:`.tricyclist` (Psiaki's blind
tricyclist), :mod:`.radio` (the paper's radio experiments, Tables V/VI),
:mod:`.real` (the public real logs), :mod:`.speed` (time per step), :mod:`.peers`
(reference implementations to compare speed with).
"""
