#!/usr/bin/env python3
"""Builds day-aug11.csv, one day at 15-minute slots: PV output from the NREL TMY3 file
pvlib bundles, and a stylised residential load shape. README.md gives the sources and the
method; run `python3 build.py PATH/TO/723170TYA.CSV` to rebuild the file byte for byte."""
import csv
import math
import sys

DAY = "08/11"  # a clear morning, then a cloud ramp after 14:00 (GHI 838 -> 226 W/m^2)


def ghi_hourly(path):
    rows = list(csv.reader(open(path, newline="")))[2:]
    out = [float(r[4]) for r in rows if r[0].startswith(DAY + "/")]
    assert len(out) == 24, len(out)
    return out


def pv_per_unit(ghi, t):
    """GHI at time t (hours), per unit of 1000 W/m^2. TMY3 values are hourly means ending at
    the stated hour, so hour h (1..24) is placed at h - 0.5; linear in between, zero outside
    the first and last lit hours' midpoints (night)."""
    pts = [(h + 0.5, ghi[h]) for h in range(24)]
    if t <= pts[0][0]:
        return pts[0][1] / 1000.0
    for (t0, g0), (t1, g1) in zip(pts, pts[1:]):
        if t0 <= t <= t1:
            return (g0 + (g1 - g0) * (t - t0) / (t1 - t0)) / 1000.0
    return pts[-1][1] / 1000.0


def load_shape(t):
    """Stylised residential day: a night base of 0.45, a morning peak near 07:30 and the
    evening peak near 19:00, normalised so that the day's largest slot is 1."""
    g = lambda c, w: math.exp(-(((t - c) / w) ** 2))
    return 0.45 + 0.25 * g(7.5, 1.5) + 0.55 * g(19.0, 2.5) + 0.12 * g(13.0, 4.0)


def main(path):
    ghi = ghi_hourly(path)
    mids = [k / 4 + 1 / 8 for k in range(96)]
    loads = [load_shape(t) for t in mids]
    peak = max(loads)
    print("# One day at 15-minute slots (slot k covers k/4 .. (k+1)/4 h local standard time).")
    print("# pv: NREL TMY3 Greensboro NC (station 723170), the 11 August record, GHI / 1000 W/m^2,")
    print("#     hourly means interpolated linearly to slot midpoints (see README.md); as distributed")
    print("#     with pvlib-python 0.16.1 (pvlib/data/723170TYA.CSV, BSD 3-clause).")
    print("# load: stylised residential shape (README.md), multiplier of the case's loads, peak 1.")
    print("slot,load,pv")
    for k, t in enumerate(mids):
        print(f"{k},{loads[k] / peak:.4f},{pv_per_unit(ghi, t):.4f}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "../../../../shared/data/tmy3/723170TYA.CSV")
