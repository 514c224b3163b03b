"""Plot a shaker run: mean particle charge vs time, approaching the stationary charge.

Yade runs Debian's system python, which has no matplotlib; plot from the project's venv::

    .venv/bin/python clients/yade/plot.py shaker_out            # writes shaker_out/charge.png

Reads ``charges.csv`` (``time_s,particle,radius_m,charge_C``) and ``summary.json`` written by
``clients/yade/shaker.py`` and draws the mean charge (C) over the particles, its ±1 std band
across particles, and the stationary (saturation) charge ``q*`` of the recorded impacts
(docs/model.md §6: Δq = σ_q A_r (1 − q/q_∞) relaxes every particle toward it).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray


def charge_history(
    path: Path,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Times (s), mean and std of the particle charges (C) at each snapshot of ``charges.csv``."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.size == 0:
        raise ValueError(f"{path}: no charge snapshots")
    times, inverse = np.unique(data[:, 0], return_inverse=True)
    count = np.bincount(inverse).astype(np.float64)
    mean = np.bincount(inverse, weights=data[:, 3]) / count
    var = np.bincount(inverse, weights=data[:, 3] ** 2) / count - mean**2
    return times, mean, np.sqrt(np.maximum(var, 0.0))


def plot_run(out_dir: Path, png: Path | None = None) -> Path:
    """Draw ``charge.png`` for one shaker output directory and return its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    times, mean, std = charge_history(out_dir / "charges.csv")
    summary: dict[str, Any] = json.loads((out_dir / "summary.json").read_text())
    settings = summary["settings"]
    fig, ax = plt.subplots(figsize=(6.4, 4.0), layout="constrained")
    scale = 1e12  # C -> pC
    ax.plot(times, mean * scale, color="C0", label="mean particle charge (Yade + roughcharge)")
    ax.fill_between(
        times,
        (mean - std) * scale,
        (mean + std) * scale,
        color="C0",
        alpha=0.25,
        label="±1 std over particles",
    )
    q_star = summary.get("mean_stationary_charge_C")
    if q_star is not None:
        ax.axhline(
            q_star * scale,
            color="k",
            ls="--",
            label=f"stationary charge of the recorded impacts ({q_star * scale:.2f} pC)",
        )
    ax.set_xlabel("time (s)")
    ax.set_ylabel("charge (pC)")
    ax.set_title(
        f"{summary['particles']} PE spheres, A = {settings['amplitude_m'] * 1e3:g} mm, "
        f"f = {settings['frequency_hz']:g} Hz, mean u_n = "
        f"{summary['mean_impact_velocity_m_s']:.2f} m/s",
        fontsize=10,
    )
    ax.legend(fontsize=8, loc="upper right")
    target = png if png is not None else out_dir / "charge.png"
    fig.savefig(target, dpi=130)
    plt.close(fig)
    return target


def main(argv: list[str] | None = None) -> int:
    """Command line: ``plot.py OUT_DIR [-o PNG]``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("out_dir", type=Path, help="output directory of shaker.py")
    parser.add_argument("-o", "--output", type=Path, help="PNG path (default OUT_DIR/charge.png)")
    args = parser.parse_args(argv)
    for name in ("charges.csv", "summary.json"):
        if not (args.out_dir / name).is_file():
            print(
                f"plot.py: error: {args.out_dir / name} not found (run shaker.py first)",
                file=sys.stderr,
            )
            return 2
    print(plot_run(args.out_dir, args.output))
    return 0


if __name__ == "__main__":
    sys.exit(main())
