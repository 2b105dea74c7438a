"""Numerics: Gaussians and mixtures, the Kalman steps, resampling, DBSCAN, compiled kernels.

The bottom layer: pure functions on arrays ``(N, n)`` / ``(N, n, n)``, no models,
no filters. :mod:`.gaussian` (Cholesky, sampling, mixture moments, the MI bound of
eq. 8), :mod:`.kalman` (EKF/UKF updates), :mod:`.resampling` (eq. 14's schemes),
:mod:`.dbscan` (PGM clustering), :mod:`.reduction` (the GMF's mixture reduction),
:mod:`.kernels` (optional numba kernels).
"""
