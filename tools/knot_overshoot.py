#!/usr/bin/env python3
"""Largest acceleration the controller commands between the knots of a
TRAJ.json, as a share of the joint limits.

The executor interpolates a quintic trajectory with Hermite polynomials
through each pair of knots (position, velocity, acceleration at both ends,
firmware/src/interpolate.rs). This evaluates the same polynomial,
independently, at 40 points per segment.

    python3 tools/knot_overshoot.py TRAJ.json A0,A1,A2,A3,A4,A5
"""

import json
import sys


def quintic_acceleration(p0, v0, a0, p1, v1, a1, T, s):
    """Second derivative of the quintic Hermite segment at s in [0, 1]."""
    h = p1 - p0
    c2 = a0 / 2
    c3 = (20 * h - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T * T) / (2 * T**3)
    c4 = (-30 * h + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T * T) / (2 * T**4)
    c5 = (12 * h - 6 * (v1 + v0) * T + (a1 - a0) * T * T) / (2 * T**5)
    t = s * T
    return 2 * c2 + 6 * c3 * t + 12 * c4 * t * t + 20 * c5 * t**3


def main():
    path, limits = sys.argv[1], [float(x) for x in sys.argv[2].split(",")]
    doc = json.load(open(path))
    knots = doc.get("knots") or doc["trajectory"]["knots"]
    at_knots = max(abs(k["qdd"][j]) / limits[j] for k in knots for j in range(len(limits)))
    worst, where = 0.0, None
    for i in range(len(knots) - 1):
        k0, k1 = knots[i], knots[i + 1]
        T = k1["t_s"] - k0["t_s"]
        for j, limit in enumerate(limits):
            for n in range(1, 40):
                a = quintic_acceleration(
                    k0["q"][j], k0["qd"][j], k0["qdd"][j],
                    k1["q"][j], k1["qd"][j], k1["qdd"][j], T, n / 40,
                )
                if abs(a) / limit > worst:
                    worst, where = abs(a) / limit, (i + 1, j)
    print(
        f"{path}: largest |qdd| / limit at the knots {at_knots:.4f}, "
        f"between them {worst:.4f} (segment ending at knot {where[0]}, joint {where[1]})"
    )


if __name__ == "__main__":
    main()
