"""The loopback harness shared by the Python package's tests against the real `vapo-synth serve`
(test_package_client.py, test_package_streaming.py):

    Server              `vapo-synth serve` as a child process on 127.0.0.1:0, its token passed through the
                        environment (never on the command line), JSON request logs read from stderr all the
                        time (`lines`, parsed by `requests()` / `requests_until()`).
    Proxy               a TCP proxy on 127.0.0.1 in front of the server that records every request head and
                        can cut the connection of a matching request after a number of answer bytes (to
                        test resumed downloads).
    serve_behind_proxy  a context manager giving (server, proxy) and closing both (proxy first).
    new_token           a fresh random bearer token.
    CAMERA, POISON_SEED the tiny camera both test modules' specs use, and the seed that makes a job fail
                        (passed to the server as VAPO_TEST_PANIC_SEED by `serve_behind_proxy`).

Imported as a plain module: pytest's default ("prepend") import mode puts tests/python, which holds
conftest.py and no __init__.py, on sys.path.
"""

import contextlib
import json
import os
import re
import secrets
import socket
import subprocess
import threading
import time
from pathlib import Path

CAMERA = {"fx": 150, "fy": 150, "cx": 40, "cy": 30, "width": 80, "height": 60}
POISON_SEED = 4242  # the server's VAPO_TEST_PANIC_SEED: a job with this seed fails


def new_token():
    """A fresh bearer token, "tok-" and 24 hex digits."""
    return "tok-" + secrets.token_hex(12)


class Server:
    """`vapo-synth serve` on 127.0.0.1:0 with one token from the environment (never on the command
    line) and JSON request logs; stderr is read all the time (kept in `lines`).

    `extra` are further command-line arguments (str() of each), `env_extra` further environment
    variables; VAPO_TOKEN and VAPO_TOKENS of the test's own environment are never passed on."""

    def __init__(self, vapo_bin, data, token, *extra, env_extra=None):
        self.data = Path(data)
        self.cmd = [
            str(vapo_bin), "serve", "--data", str(data), "--addr", "127.0.0.1:0",
            "--min-free-mb", "1", "--log-format", "json", *map(str, extra),
        ]
        env = {k: v for k, v in os.environ.items() if k not in ("VAPO_TOKEN", "VAPO_TOKENS")}
        env.update(env_extra or {})
        env["VAPO_TOKENS"] = token
        self.proc = subprocess.Popen(
            self.cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env
        )
        first = self.proc.stderr.readline()
        if not first.startswith("listening on http://"):
            self.proc.kill()
            raise RuntimeError(f"serve did not start: {first}{self.proc.stderr.read()}")
        self.url = first.strip().removeprefix("listening on ")
        self.port = int(self.url.rsplit(":", 1)[1])
        self.lines = []
        threading.Thread(target=lambda: [self.lines.append(x) for x in self.proc.stderr], daemon=True).start()

    def requests(self):
        """The request log lines (method, path, status), parsed."""
        out = []
        for line in list(self.lines):
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if rec.get("message") == "request":
                out.append(rec)
        return out

    def requests_until(self, done, timeout=10.0):
        """The parsed request log once `done(requests)` holds (the log is read by a thread: a line
        may arrive a moment after its answer)."""
        deadline = time.monotonic() + timeout
        while True:
            reqs = self.requests()
            if done(reqs) or time.monotonic() > deadline:
                return reqs
            time.sleep(0.02)

    def close(self):
        self.proc.kill()
        self.proc.wait()


class Proxy:
    """A TCP proxy 127.0.0.1:port -> the server that records every request head and, while `cuts` is
    positive, closes the connection of a request matching `cut_pattern` (without a Range header) after
    `cut_after` bytes of the answer."""

    def __init__(self, upstream_port):
        self.upstream = upstream_port
        self.heads = []
        self.cut_pattern = None
        self.cut_after = 4096
        self.cuts = 0
        self.cut_done = []
        self.lock = threading.Lock()
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.url = f"http://127.0.0.1:{self.port}"
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            threading.Thread(target=self._handle, args=(conn,), daemon=True).start()

    def _handle(self, conn):
        up = socket.create_connection(("127.0.0.1", self.upstream))
        head = b""
        while b"\r\n\r\n" not in head:
            data = conn.recv(65536)
            if not data:
                break
            head += data
        text = head.split(b"\r\n\r\n", 1)[0].decode("latin-1")
        with self.lock:
            self.heads.append(text)
            # Only a first request is cut, never a resumed one (with a Range header).
            cut = (
                self.cuts > 0
                and self.cut_pattern is not None
                and re.search(self.cut_pattern, text.split("\r\n", 1)[0])
                and not re.search(r"(?im)^range:", text)
            )
            if cut:
                self.cuts -= 1
        up.sendall(head)

        def client_to_server():
            try:
                while True:
                    data = conn.recv(65536)
                    if not data:
                        break
                    up.sendall(data)
            except OSError:
                pass

        threading.Thread(target=client_to_server, daemon=True).start()
        sent = 0
        try:
            while True:
                data = up.recv(65536)
                if not data:
                    break
                if cut and sent + len(data) >= self.cut_after:
                    conn.sendall(data[: self.cut_after - sent])
                    self.cut_done.append(text.split("\r\n", 1)[0])
                    break
                conn.sendall(data)
                sent += len(data)
        except OSError:
            pass
        finally:
            for s in (conn, up):
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                s.close()

    def request_lines(self):
        """The request line ("GET /path HTTP/1.1") of every request head seen so far."""
        return [h.split("\r\n", 1)[0] for h in self.heads]

    def close(self):
        self.sock.close()


@contextlib.contextmanager
def serve_behind_proxy(vapo_bin, data, token, *extra, poison_seed=POISON_SEED, env_extra=None):
    """A `Server` (with `extra` arguments; VAPO_TEST_PANIC_SEED=poison_seed unless that is None, and
    `env_extra`) and a `Proxy` in front of it, as (server, proxy); both are closed on exit, the proxy
    first."""
    env = {} if poison_seed is None else {"VAPO_TEST_PANIC_SEED": str(poison_seed)}
    env.update(env_extra or {})
    server = Server(vapo_bin, data, token, *extra, env_extra=env)
    try:
        proxy = Proxy(server.port)
        try:
            yield server, proxy
        finally:
            proxy.close()
    finally:
        server.close()
