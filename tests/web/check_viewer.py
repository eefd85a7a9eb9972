#!/usr/bin/env python3
"""Opens `swarm view --web`'s URL in headless chromium and checks that the web viewer loaded the run.

Used by tests/tests/web_viewer.rs; prints one JSON object (what it saw) on stdout and exits 0
only when every check passed, else 1 with the failed checks on stderr.

What it checks, in the page that the URL opens:
  - the viewer page, its JS and its wasm are served (HTTP 200);
  - the wasm viewer started (its `WebHandle`, caught when index.html starts it) and did not panic;
  - the viewer's gRPC-web call to the recording's proxy (`/rerun.sdk_comms...` on the gRPC port)
    got HTTP 200 and a stream of bytes, counted from the DevTools protocol;
  - the viewer's active recording is the run (its recording id is the run id) and its `round`
    timeline covers rounds 0..=ROUNDS (asked from the viewer itself: `get_timeline_time_range`);
  - the screenshot is not blank and differs from the same viewer opened without a recording.

Chromium is Debian's (/usr/bin/chromium), with software WebGL (SwiftShader).
"""

import argparse
import base64
import json
import sys
import time
from urllib.parse import urlsplit

from playwright.sync_api import sync_playwright

CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
    "--no-sandbox",
    "--disable-dev-shm-usage",
]

# Rerun's index.html keeps its `WebHandle` in a local variable (its `window._handle` is the
# value `start` resolves to, nothing): catch the handle when `start` is called, before any page
# script runs it, and note when the app has started.
CATCH_HANDLE_JS = """(() => {
  const iv = setInterval(() => {
    try {
      if (typeof wasm_bindgen === 'undefined' || !wasm_bindgen.WebHandle) return;
      const proto = wasm_bindgen.WebHandle.prototype;
      const start = proto.start;
      proto.start = function (canvas) {
        window.__swarm_handle = this;
        return start.call(this, canvas).then((v) => { window.__swarm_started = true; return v; });
      };
      clearInterval(iv);
    } catch (e) {}
  }, 2);
})();"""

# Pixel statistics of two PNGs (base64), computed in the browser (no imaging library needed).
COMPARE_JS = """async ([a, b]) => {
  const load = async (b64) => {
    const bytes = Uint8Array.from(atob(b64), c => c.charCodeAt(0));
    const bmp = await createImageBitmap(new Blob([bytes], {type: 'image/png'}));
    const c = new OffscreenCanvas(bmp.width, bmp.height);
    const ctx = c.getContext('2d');
    ctx.drawImage(bmp, 0, 0);
    return ctx.getImageData(0, 0, bmp.width, bmp.height).data;
  };
  const x = await load(a), y = await load(b);
  const colours = new Set();
  let differ = 0;
  const n = Math.min(x.length, y.length) / 4;
  for (let i = 0; i < n; i++) {
    const k = 4 * i;
    if (i % 7 === 0) colours.add((x[k] << 16) | (x[k + 1] << 8) | x[k + 2]);
    const d = Math.abs(x[k] - y[k]) + Math.abs(x[k + 1] - y[k + 1]) + Math.abs(x[k + 2] - y[k + 2]);
    if (d > 24) differ++;
  }
  return {pixels: n, colours: colours.size, differing: differ / n};
}"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--url", required=True, help="the URL swarm view --web printed")
    ap.add_argument("--run-id", required=True)
    ap.add_argument("--rounds", type=int, required=True, help="the last round to expect, at least")
    ap.add_argument("--screenshot", required=True, help="where to save the screenshot (PNG)")
    ap.add_argument("--timeout", type=float, default=150.0, help="seconds for the whole check")
    ap.add_argument("--width", type=int, default=1600)
    ap.add_argument("--height", type=int, default=900)
    a = ap.parse_args()

    deadline = time.monotonic() + a.timeout
    grpc = urlsplit(a.url.split("url=", 1)[1].replace("%2B", "+"))  # rerun+http://HOST:PORT/proxy
    grpc_origin = f"http://{grpc.netloc}"
    seen = {"console": [], "served": {}, "proxy_calls": [], "proxy_status": [], "proxy_bytes": 0}
    failed = []

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
        page = browser.new_page(viewport={"width": a.width, "height": a.height})
        page.add_init_script(CATCH_HANDLE_JS)
        page.on("console", lambda m: seen["console"].append(f"{m.type}: {m.text}"[:300]))
        page.on("pageerror", lambda e: seen["console"].append(f"pageerror: {e}"[:300]))
        proxy_requests = set()

        def on_response(r):
            u = r.url
            if u.startswith(grpc_origin):
                seen["proxy_status"].append([urlsplit(u).path, r.status])
            else:
                seen["served"][urlsplit(u).path] = r.status

        page.on("response", on_response)
        cdp = page.context.new_cdp_session(page)
        cdp.send("Network.enable")

        def on_request(ev):
            u = ev["request"]["url"]
            if u.startswith(grpc_origin):
                proxy_requests.add(ev["requestId"])
                seen["proxy_calls"].append(urlsplit(u).path)

        def on_data(ev):
            if ev["requestId"] in proxy_requests:
                seen["proxy_bytes"] += ev.get("dataLength", 0)

        cdp.on("Network.requestWillBeSent", on_request)
        cdp.on("Network.dataReceived", on_data)

        page.goto(a.url, wait_until="load", timeout=60_000)
        left = lambda: max(1.0, deadline - time.monotonic()) * 1000  # noqa: E731
        try:
            page.wait_for_function("() => window.__swarm_started === true", timeout=left())
        except Exception as e:  # noqa: BLE001
            failed.append(f"the wasm viewer did not start: {e}")

        state = {}
        if not failed:
            # The viewer receives the recording: wait until its `round` timeline reaches ROUNDS.
            while time.monotonic() < deadline:
                state = page.evaluate(
                    """() => {
                      const h = window.__swarm_handle;
                      const rid = h.get_active_recording_id();
                      return {
                        panicked: h.has_panicked(),
                        panic: h.panic_message() || null,
                        recording_id: rid || null,
                        timeline: rid ? (h.get_active_timeline(rid) || null) : null,
                        range: rid ? (h.get_timeline_time_range(rid, 'round') || null) : null,
                      };
                    }"""
                )
                rng = state.get("range") or {}
                if state.get("panicked") or (
                    state.get("recording_id") == a.run_id and (rng.get("max") or -1) >= a.rounds
                ):
                    break
                time.sleep(0.5)
            # Let it draw the last round.
            time.sleep(4)
        seen["viewer"] = state

        shot = page.screenshot(path=a.screenshot)
        # The same viewer without a recording (its welcome screen), for comparison.
        empty = browser.new_page(viewport={"width": a.width, "height": a.height})
        empty.add_init_script(CATCH_HANDLE_JS)
        base = a.url.split("?", 1)[0]
        empty.goto(base, wait_until="load", timeout=60_000)
        try:
            empty.wait_for_function("() => window.__swarm_started === true", timeout=60_000)
            time.sleep(4)
        except Exception as e:  # noqa: BLE001
            seen["console"].append(f"the empty viewer did not start: {e}")
        empty_shot = empty.screenshot()
        stats = empty.evaluate(
            COMPARE_JS,
            [base64.b64encode(shot).decode(), base64.b64encode(empty_shot).decode()],
        )
        seen["screenshot"] = stats
        browser.close()

    for path in ["/", "/re_viewer.js", "/re_viewer_bg.wasm"]:
        if seen["served"].get(path) != 200:
            failed.append(f"{path} was not served (status {seen['served'].get(path)})")
    v = seen.get("viewer") or {}
    if v.get("panicked"):
        failed.append(f"the viewer panicked: {v.get('panic')}")
    if not seen["proxy_calls"]:
        failed.append(f"the viewer never called the gRPC proxy at {grpc_origin}")
    elif not any(s == 200 for _, s in seen["proxy_status"]):
        failed.append(f"no call to the gRPC proxy succeeded: {seen['proxy_status']}")
    if seen["proxy_bytes"] < 1000:
        failed.append(f"only {seen['proxy_bytes']} bytes came from the gRPC proxy")
    if v.get("recording_id") != a.run_id:
        failed.append(f"the viewer's recording is {v.get('recording_id')!r}, not the run {a.run_id!r}")
    rng = v.get("range") or {}
    if rng.get("min") != 0 or (rng.get("max") or -1) < a.rounds:
        failed.append(f"the viewer's `round` timeline is {rng}, not 0..={a.rounds}")
    st = seen["screenshot"]
    if st["colours"] < 8:
        failed.append(f"the screenshot is blank ({st['colours']} colours)")
    if st["differing"] < 0.05:
        failed.append(f"the screenshot hardly differs from an empty viewer's ({st['differing']:.3f})")

    seen["failed"] = failed
    print(json.dumps(seen, indent=1))
    if failed:
        print("check_viewer: FAILED:\n  " + "\n  ".join(failed), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
