"""GMF and PF against the exact Kalman posterior on the 2-D test model, over many seeds.

Measures the *bias* of each filter's posterior mean relative to the Kalman mean (in
posterior σ and in Monte Carlo standard errors over the seeds) and the ratio of its
posterior variances to the Kalman ones, after 50 steps of the model in
``tests/conftest.py`` (data from seed 100). Quoted in ``docs/filters.md``::

    python scripts/gmf_linear_bias.py --seeds 12 --particles 5000
"""

from __future__ import annotations

import argparse

import numpy as np

import gmfloc
from gmfloc.models import LinearGaussian

F = np.array([[0.9, 0.2], [-0.1, 0.8]])
Q = np.array([[0.3, 0.05], [0.05, 0.2]])
H = np.array([[1.0, 0.0]])
R = np.array([[0.5]])
MU0, P0 = np.zeros(2), np.diag([2.0, 1.0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--particles", type=int, default=5000)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--filters", default="gmf,pf")
    args = ap.parse_args()
    model = LinearGaussian(F, Q, H, R)
    _, z = model.simulate(np.random.default_rng(100), [1.0, -1.0], args.steps)
    kf = gmfloc.make_filter("ekf", model)  # exact on a linear model
    kf.initialize(MU0, P0)
    for k in range(1, args.steps + 1):
        kf.step(k, z[k])
    x_kf, P_kf = kf.estimate()
    sd = np.sqrt(np.diag(P_kf))
    print(f"{'filter':6s} {'bias/σ':>18s} {'bias/SE(seeds)':>18s} {'var ratio':>16s}")
    for name in args.filters.split(","):
        est, var = [], []
        for s in range(args.seeds):
            f = gmfloc.make_filter(name, model, n_particles=args.particles, rng=s)
            f.initialize(MU0, P0)
            for k in range(1, args.steps + 1):
                f.step(k, z[k])
            m, c = f.estimate()
            est.append(m)
            var.append(np.diag(c))
        est, var = np.array(est), np.array(var)
        bias = est.mean(0) - x_kf
        se = est.std(0, ddof=1) / np.sqrt(args.seeds)
        print(f"{name:6s} {np.array2string(bias / sd, precision=4):>18s} "
              f"{np.array2string(bias / se, precision=2):>18s} "
              f"{np.array2string(var.mean(0) / np.diag(P_kf), precision=3):>16s}")


if __name__ == "__main__":
    main()
