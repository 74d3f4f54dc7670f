#!/usr/bin/env python3
"""Frame lag and set latency of a run's control socket.

    target/release/rt-runner run config/crane-live.toml --control /tmp/crane.sock &
    scripts/control-latency.py /tmp/crane.sock

Subscribes to the default columns and sends 100 `set`s of
optimizer.parameters.q_cart_pos, one every 100 ms, then stops the run. Prints the frames'
lag (`run_step - last_step`, in steps) and the time from sending a `set` to its answer
(which comes once the RT thread applied the change and its events.csv row is written),
each as p50, p99 and max.
"""
import json
import socket
import sys
import threading
import time


def connect(path):
    s = socket.socket(socket.AF_UNIX)
    s.connect(path)
    return s.makefile("rw")


def request(f, obj):
    f.write(json.dumps(obj) + "\n")
    f.flush()
    return json.loads(f.readline())


def quantile(values, q):
    v = sorted(values)
    return v[min(len(v) - 1, round((len(v) - 1) * q))]


def main():
    path = sys.argv[1]
    c = connect(path)
    while request(c, {"op": "status"})["state"] != "running":
        time.sleep(0.05)
    lags = []

    def subscriber():
        f = connect(path)
        request(f, {"op": "subscribe"})
        for line in f:
            frame = json.loads(line)
            if frame["type"] != "frame":
                break
            lags.append(frame["run_step"] - frame["last_step"])

    t = threading.Thread(target=subscriber, daemon=True)
    t.start()
    set_ms = []
    for i in range(100):
        t0 = time.perf_counter()
        r = request(c, {"op": "set", "changes": {"optimizer.parameters.q_cart_pos": 20.0 + i % 10}})
        set_ms.append((time.perf_counter() - t0) * 1e3)
        if not r["ok"]:
            sys.exit(f"set refused: {r}")
        time.sleep(0.1)
    request(c, {"op": "stop"})
    t.join(5)
    print(f"frame lag ({len(lags)} frames): p50 {quantile(lags, .5)} steps, "
          f"p99 {quantile(lags, .99)} steps, max {max(lags)} steps")
    print(f"set to answer ({len(set_ms)} changes): p50 {quantile(set_ms, .5):.2f} ms, "
          f"p99 {quantile(set_ms, .99):.2f} ms, max {max(set_ms):.2f} ms")


if __name__ == "__main__":
    main()
