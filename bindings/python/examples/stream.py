"""A navigation host in Python: stream a mission log's samples in time order
through an ``auvnav.Navigator`` and read the estimate at 10 Hz, the way
``auvnav run`` replays a log; print the last estimate and the time taken.

    python bindings/python/examples/stream.py LOG_DIR [FILTER] [PARTICLES]
"""

import math
import sys
import time

import auvnav

# At equal times the measurements come before the IMU sample, so that the
# filter predicts to that instant and updates before the next interval.
RANK = {"compass": 1, "dvl": 2, "gps": 3, "gps_fix": 4, "depth": 5, "imu": 9}


def samples(log, t0):
    """Every sample of ``log`` (``auvnav.read_log``) from time ``t0`` on, as
    (stream, row) pairs merged by time (stable: each stream keeps its order)."""
    merged = []
    for stream, rank in RANK.items():
        cols = log.get(stream)
        if cols is None:
            continue
        rows = zip(*(c.tolist() for c in cols.values()))
        merged.extend((row[0], rank, stream, row) for row in rows if row[0] >= t0)
    merged.sort(key=lambda s: (s[0], s[1]))
    return [(stream, row) for _, _, stream, row in merged]


def replay(nav, log, rate_hz=10.0):
    """Push every sample through ``nav``; read the estimate at the first IMU
    sample at or after each output instant (``auvnav run``'s schedule)."""
    period, next_out = 1.0 / rate_hz, nav.time
    estimates = []
    for stream, row in samples(log, nav.time):
        nav.push(stream, row)
        if stream == "imu" and nav.time >= next_out - 1e-9:
            estimates.append(nav.estimate())
            next_out += period * max(math.floor((nav.time - next_out) / period + 1.0), 1)
    nav.flush()
    return estimates


def main():
    log_dir = sys.argv[1]
    name = sys.argv[2] if len(sys.argv) > 2 else "eskf"
    particles = int(sys.argv[3]) if len(sys.argv) > 3 else None
    log = auvnav.read_log(log_dir)
    nav = auvnav.Navigator.from_log(log_dir, name, particles=particles)
    t = time.perf_counter()
    estimates = replay(nav, log)
    wall = time.perf_counter() - t
    last = estimates[-1]
    print(f"{name}: {len(estimates)} estimates in {wall:.2f} s; last at t = {last['t']:.2f} s: "
          f"x {last['x']:.3f} y {last['y']:.3f} z {last['z']:.3f} m, sigma_x {last['sx']:.3f} m")


if __name__ == "__main__":
    main()
