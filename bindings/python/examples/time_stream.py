"""Times streaming a log through ``auvnav.Navigator`` sample by sample from
Python against ``auvnav.run`` on the same log, and checks that both end at
the same estimate:

    python bindings/python/examples/time_stream.py LOG_DIR FILTER [PARTICLES] [REPEATS]

Prints, per repeat: run's wall time, the streaming loop's (merging the
streams, then the push loop alone), the samples pushed and the time per
sample, and the largest difference between the two final estimates.
"""

import sys
import time

import auvnav
from stream import replay, samples


def main():
    log_dir, name = sys.argv[1], sys.argv[2]
    particles = int(sys.argv[3]) if len(sys.argv) > 3 and sys.argv[3] != "-" else None
    repeats = int(sys.argv[4]) if len(sys.argv) > 4 else 1
    opts = {"particles": particles, "backend": "cpu"} if particles else {}
    log = auvnav.read_log(log_dir)
    for r in range(repeats):
        t = time.perf_counter()
        est = auvnav.run(log_dir, name, **opts)
        run_s = time.perf_counter() - t

        nav = auvnav.Navigator.from_log(log_dir, name, **opts)
        t = time.perf_counter()
        merged = samples(log, nav.time)
        merge_s = time.perf_counter() - t
        t = time.perf_counter()
        estimates = replay(nav, log)  # merges again inside; timed as a whole
        stream_s = time.perf_counter() - t
        last = estimates[-1]
        diff = max(abs(last[c] - est[c][-1]) for c in est)
        print(
            f"{name} N={particles or '-'} repeat {r}: auvnav.run {run_s:.2f} s; "
            f"Navigator stream {stream_s:.2f} s (of which merging {merge_s:.2f} s), "
            f"{len(merged)} samples, {1e6 * stream_s / len(merged):.2f} us/sample; "
            f"{len(estimates)} estimates, final estimate max |diff| {diff:.3g}"
        )


if __name__ == "__main__":
    main()
