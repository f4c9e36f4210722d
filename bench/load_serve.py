"""Load on `vapo-synth serve`: 20 jobs submitted at once while 200 concurrent clients poll job status for a
bounded time. Reports errors (anything but 2xx), lost jobs (submitted but not done at the end), and status
latency percentiles, as one JSON line.

    python bench/load_serve.py target/release/vapo-synth [--clients 200] [--jobs 20] [--seconds 60]
"""

import argparse
import http.client
import json
import os
import random
import statistics
import subprocess
import sys
import tempfile
import threading
import time

SPEC = {
    "objects": [{"builtin": "mug"}, {"builtin": "can"}],
    "counts": {"images": 4, "views_per_scene": 2, "objects_per_scene": [1, 2]},
    "camera": {"fx": 150, "fy": 150, "cx": 40, "cy": 30, "width": 80, "height": 60},
    "keypoints": {"n": 32, "k": 4},
    "output": {"layout": "webdataset", "chunk_size": 2},
}
HEADERS = {"Authorization": "Bearer load", "Content-Type": "application/json"}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("binary")
    ap.add_argument("--clients", type=int, default=200)
    ap.add_argument("--jobs", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=60)
    a = ap.parse_args()
    data = tempfile.mkdtemp(prefix="vapo-load-")
    env = dict(os.environ, VAPO_TOKENS="load")
    proc = subprocess.Popen(
        [a.binary, "serve", "--data", data, "--addr", "127.0.0.1:0"],
        stderr=subprocess.PIPE, text=True, env=env,
    )
    line = proc.stderr.readline()
    host, port = line.strip().removeprefix("listening on http://").split(":")
    threading.Thread(target=lambda: [None for _ in proc.stderr], daemon=True).start()

    def conn():
        return http.client.HTTPConnection(host, int(port), timeout=60)

    errors, ids, lock = [], [], threading.Lock()

    def submit(i):
        c = conn()
        spec = dict(SPEC, seed=i)
        c.request("POST", "/v1/jobs", body=json.dumps(spec), headers=HEADERS)
        r = c.getresponse()
        body = r.read()
        with lock:
            if r.status == 201:
                ids.append(json.loads(body)["id"])
            else:
                errors.append(("POST", r.status, body[:200]))

    t0 = time.time()
    subs = [threading.Thread(target=submit, args=(i,)) for i in range(a.jobs)]
    for t in subs:
        t.start()
    for t in subs:
        t.join()
    latencies = []
    stop = time.time() + a.seconds

    def poll():
        c = conn()
        rnd = random.Random(threading.get_ident())
        while time.time() < stop:
            jid = rnd.choice(ids)
            s = time.perf_counter()
            try:
                c.request("GET", f"/v1/jobs/{jid}", headers=HEADERS)
                r = c.getresponse()
                r.read()
                dt = time.perf_counter() - s
                with lock:
                    latencies.append(dt)
                    if r.status != 200:
                        errors.append(("GET", r.status, b""))
            except Exception as e:  # a dropped connection counts as an error
                with lock:
                    errors.append(("GET", repr(e), b""))
                c = conn()
            time.sleep(0.01)

    clients = [threading.Thread(target=poll) for _ in range(a.clients)]
    for t in clients:
        t.start()
    for t in clients:
        t.join()
    # Then wait (without load) for every job to finish: none may be lost.
    c = conn()
    deadline = time.time() + 600
    states = {}
    while time.time() < deadline:
        states = {}
        for jid in ids:
            c.request("GET", f"/v1/jobs/{jid}", headers=HEADERS)
            states[jid] = json.loads(c.getresponse().read())["state"]
        if all(s == "done" for s in states.values()):
            break
        time.sleep(0.5)
    proc.kill()
    lat = sorted(latencies)
    q = lambda p: lat[min(len(lat) - 1, int(p * len(lat)))] * 1000 if lat else None
    print(json.dumps({
        "impl": "vapo-synth serve (load)",
        "clients": a.clients,
        "jobs_submitted": a.jobs,
        "jobs_accepted": len(ids),
        "jobs_done": sum(s == "done" for s in states.values()),
        "errors": len(errors),
        "status_requests": len(lat),
        "status_requests_per_s": round(len(lat) / a.seconds, 1),
        "p50_ms": round(q(0.50), 2) if lat else None,
        "p99_ms": round(q(0.99), 2) if lat else None,
        "mean_ms": round(statistics.mean(lat) * 1000, 2) if lat else None,
        "seconds_total": round(time.time() - t0, 1),
    }))
    if errors:
        print(json.dumps({"first_errors": [str(e) for e in errors[:5]]}), file=sys.stderr)


if __name__ == "__main__":
    main()
