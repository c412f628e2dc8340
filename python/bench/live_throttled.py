"""A live drag over a slow link: the studio's binary stream (`GET live/frames`) read
through a proxy that throttles it, with the mouse moves posted as the page posts them.

    python3 python/bench/live_throttled.py [--mbit 20] [--idrag PATH]
        [--model checkpoints/tables --shape 0 --source 0,0.360494,0 --length 0.14]

Starts `idrag studio`, fetches the page's mesh through the proxy, drags the source
point up by `--length` in 60 moves 16 ms apart and releases. Prints the surfaces a
second the client got while the mouse moved (mesh and offsets frames), the stream's
MB/s and the time from release to the final surface. Needs only the standard library.
"""

import argparse
import http.client
import json
import socket
import struct
import subprocess
import threading
import time


def throttling_proxy(upstream, rate):
    """A local port whose connections go to `upstream`, the replies at `rate` bytes/s."""
    server = socket.socket()
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind(("127.0.0.1", 0))
    server.listen(8)

    def pipe(a, b, throttled):
        budget, last = 0.0, time.time()
        try:
            while data := a.recv(16384):
                sent = 0
                while sent < len(data):
                    if throttled:
                        now = time.time()
                        budget, last = min(budget + (now - last) * rate, 65536), now
                        if budget < 1024:
                            time.sleep(0.002)
                            continue
                        n = int(min(budget, len(data) - sent))
                        budget -= n
                    else:
                        n = len(data) - sent
                    b.sendall(data[sent : sent + n])
                    sent += n
        except OSError:
            pass
        finally:
            for s in (a, b):
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass

    def serve():
        while True:
            client, _ = server.accept()
            up = socket.create_connection(("127.0.0.1", upstream))
            threading.Thread(target=pipe, args=(client, up, False), daemon=True).start()
            threading.Thread(target=pipe, args=(up, client, True), daemon=True).start()

    threading.Thread(target=serve, daemon=True).start()
    return server.getsockname()[1]


def call(port, method, path, body=None, headers=None):
    """The response's body; with `headers` (a dict), its headers go there."""
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    c.request(method, path, body=None if body is None else json.dumps(body), headers={"content-type": "application/json"})
    r = c.getresponse()
    data = r.read()
    if headers is not None:
        headers.update({k.lower(): v for k, v in r.getheaders()})
    c.close()
    if r.status >= 400:
        raise SystemExit(f"{method} {path}: {r.status} {data.decode()}")
    return data


def read_frames(port, path, events, done):
    """Reads the binary stream (chunked HTTP): u32 header length, JSON header, u32
    payload length, payload; records (arrival, format, final, bytes) per message."""
    s = socket.create_connection(("127.0.0.1", port))
    s.sendall(f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n".encode())
    raw, body = b"", b""

    def more():
        nonlocal raw
        data = s.recv(65536)
        if not data:
            raise EOFError
        raw += data

    try:
        while b"\r\n\r\n" not in raw:
            more()
        status, raw = raw.split(b"\r\n\r\n", 1)
        if b" 200 " not in status.split(b"\r\n")[0]:
            raise SystemExit(f"GET {path}: {status.decode()}")
        while True:
            while b"\r\n" not in raw:
                more()
            size, rest = raw.split(b"\r\n", 1)
            n = int(size, 16)
            while len(rest) < n + 2:
                raw = size + b"\r\n" + rest
                more()
                size, rest = raw.split(b"\r\n", 1)
            body, raw = body + rest[:n], rest[n + 2 :]
            while len(body) >= 4:
                h = struct.unpack("<I", body[:4])[0]
                if len(body) < 8 + h:
                    break
                p = struct.unpack("<I", body[4 + h : 8 + h])[0]
                if len(body) < 8 + h + p:
                    break
                header = json.loads(body[4 : 4 + h])
                body = body[8 + h + p :]
                events.append((time.time(), header.get("format"), bool(header.get("final")), 8 + h + p))
                if header.get("final") or header.get("event") == "end":
                    return
            if n == 0:
                return
    except EOFError:
        return
    finally:
        done.set()


def drag_through(idrag, model, shape, source, length, mbit, port):
    """Runs the drag on `idrag studio --model MODEL [--shape SHAPE]` listening on
    `port`, its stream and the page's mesh read through a proxy at `mbit` Mbit/s.
    Returns the figures: surfaces a second while moving, the frames' formats then,
    the stream's MB/s while moving, release to the final surface (seconds, None when
    it never came) and the page mesh's bytes."""
    command = [idrag, "studio", "--model", model, "--port", str(port)]
    if shape is not None:
        command += ["--shape", str(shape)]
    studio = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(300):
            try:
                call(port, "GET", "/api/model")
                break
            except (ConnectionError, OSError):
                time.sleep(0.1)
        proxy = throttling_proxy(port, mbit * 1e6 / 8)
        session = json.loads(call(port, "POST", "/api/sessions"))["session"]
        base = f"/api/sessions/{session}"
        got = {}
        mesh = call(proxy, "GET", base + "/mesh", headers=got)
        # The stream then sends no mesh the page has (as the page names it).
        have = f"?mesh={got['x-idrag-mesh']}" if "x-idrag-mesh" in got else ""
        time.sleep(1.0)
        at = lambda s: [source[0], source[1] + length * s, source[2]]
        call(port, "POST", base + "/live", {"spec": {"constraints": [{"kind": "drag", "source": source, "target": source}]}})
        events, done = [], threading.Event()
        threading.Thread(target=read_frames, args=(proxy, base + "/live/frames" + have, events, done), daemon=True).start()
        began = time.time()
        for k in range(1, 61):
            time.sleep(0.016)
            call(port, "POST", base + "/live/target", {"target": at(k / 60)})
        released = time.time()
        call(port, "POST", base + "/live/release", {"target": at(1.0)})
        done.wait(120)
    finally:
        studio.terminate()
        studio.wait()
    moving = [e for e in events if e[0] <= released]
    final = [e for e in events if e[2]]
    kinds = {}
    for e in moving:
        kinds[e[1]] = kinds.get(e[1], 0) + 1
    seconds = released - began
    return {
        "surfaces_per_second": len(moving) / seconds,
        "formats": kinds,
        "mb_per_second": sum(e[3] for e in moving) / seconds / 1e6,
        "to_final": final[0][0] - released if final else None,
        "page_mesh_bytes": len(mesh),
    }


def main():
    a = argparse.ArgumentParser()
    a.add_argument("--mbit", type=float, default=20.0)
    a.add_argument("--idrag", default="target/release/idrag")
    a.add_argument("--model", default="checkpoints/tables")
    a.add_argument("--shape", default="0")
    a.add_argument("--source", default="0,0.360494,0")
    a.add_argument("--length", type=float, default=0.14)
    a.add_argument("--port", type=int, default=8893)
    o = a.parse_args()
    source = [float(x) for x in o.source.split(",")]
    f = drag_through(o.idrag, o.model, o.shape, source, o.length, o.mbit, o.port)
    to_final = f"{f['to_final'] * 1e3:.0f} ms" if f["to_final"] is not None else "never"
    print(f"the page's mesh: {f['page_mesh_bytes'] / 1e3:.0f} kB through the proxy")
    print(
        f"{o.mbit:g} Mbit/s: {f['surfaces_per_second']:.1f} surfaces a second while moving {f['formats']}, "
        f"{f['mb_per_second']:.2f} MB/s, release to the final surface {to_final}"
    )


if __name__ == "__main__":
    main()
