// One-off: a screenshot of a running `rotorhild --live` in Foxglove Studio 1.48's open-source
// core (@foxglove/studio-base from npm) under headless Chromium, with the shipped layout.
// Not run by CI. See README.md beside this file.
//
//   node shoot.cjs [--live ws://127.0.0.1:8765] [--wait-s 20] [--out ../../docs/img/live-view.png]
//                  [--size 1600x1000] [--chromium /usr/bin/chromium] [--layout FILE]
//                  [--at 'S:COMMAND']...
//
// --at runs COMMAND (a shell command, e.g. a `rotorhil ctl` request) S seconds after the page
// has loaded, so the Events panel has something to show.
//
// Everything listens on 127.0.0.1 only: a static server for the page, and a relay between the
// page and the daemon. The relay exists because Studio 1.48's client offers only the WebSocket
// subprotocol `foxglove.websocket.v1`, which the daemon's SDK server (foxglove 0.30) refuses; the
// relay accepts that name from the page and speaks `foxglove.sdk.v1` to the daemon, passing
// every frame through unchanged (the two are the same protocol, version 1).
"use strict";
const fs = require("fs");
const http = require("http");
const path = require("path");
const { execSync } = require("child_process");
const { WebSocket, WebSocketServer } = require("ws");
const puppeteer = require("puppeteer-core");

const args = process.argv.slice(2);
const arg = (name, dflt) => {
  const i = args.indexOf(name);
  return i >= 0 ? args[i + 1] : dflt;
};
const live = arg("--live", "ws://127.0.0.1:8765");
const waitS = Number(arg("--wait-s", "20"));
const out = path.resolve(arg("--out", path.join(__dirname, "../../docs/img/live-view.png")));
const [width, height] = arg("--size", "1600x1000").split("x").map(Number);
const chromium = arg("--chromium", "/usr/bin/chromium");
const layoutFile = path.resolve(arg("--layout", path.join(__dirname, "../../config/foxglove-layout.json")));

const types = { ".html": "text/html", ".js": "text/javascript", ".json": "application/json",
  ".wasm": "application/wasm", ".png": "image/png", ".svg": "image/svg+xml",
  ".woff2": "font/woff2", ".ttf": "font/ttf", ".css": "text/css" };

function serve() {
  const files = { "/": path.join(__dirname, "host.html"), "/host.js": path.join(__dirname, "host.js"),
    "/layout.json": layoutFile };
  const server = http.createServer((req, res) => {
    const url = new URL(req.url, "http://x");
    let file = files[url.pathname];
    if (!file && url.pathname.startsWith("/node_modules/")) {
      file = path.join(__dirname, path.normalize(url.pathname));
      if (!file.startsWith(path.join(__dirname, "node_modules"))) file = undefined;
    }
    if (!file || !fs.existsSync(file) || !fs.statSync(file).isFile()) {
      res.writeHead(404).end();
      return;
    }
    res.writeHead(200, { "content-type": types[path.extname(file)] ?? "application/octet-stream" });
    fs.createReadStream(file).pipe(res);
  });
  return new Promise((ok) => server.listen(0, "127.0.0.1", () => ok(server)));
}

let relayed = 0;
function relay() {
  const wss = new WebSocketServer({
    host: "127.0.0.1",
    port: 0,
    handleProtocols: (offered) => (offered.has("foxglove.websocket.v1") ? "foxglove.websocket.v1" : false),
  });
  wss.on("connection", (down) => {
    console.error("relay: the page connected");
    const up = new WebSocket(live, ["foxglove.sdk.v1"]);
    const early = [];
    up.on("open", () => early.splice(0).forEach(([d, b]) => up.send(d, { binary: b })));
    up.on("message", (d, b) => {
      relayed += 1;
      if (down.readyState === WebSocket.OPEN) down.send(d, { binary: b });
    });
    down.on("message", (d, b) => (up.readyState === WebSocket.OPEN ? up.send(d, { binary: b }) : early.push([d, b])));
    up.on("close", () => down.close());
    down.on("close", () => up.close());
    up.on("error", (e) => console.error("relay: daemon:", e.message));
  });
  return new Promise((ok) => wss.on("listening", () => ok(wss)));
}

(async () => {
  const server = await serve();
  const wss = await relay();
  const page = `http://127.0.0.1:${server.address().port}/`;
  const ds = `ws://127.0.0.1:${wss.address().port}`;
  const url = `${page}?ds=foxglove-websocket&ds.url=${encodeURIComponent(ds)}&layoutId=rotorhil${process.env.SHOOT_SIDEBAR ? "&sidebar=1" : ""}`;
  const browser = await puppeteer.launch({
    executablePath: chromium,
    headless: true,
    args: ["--no-sandbox", "--disable-dev-shm-usage", `--window-size=${width},${height}`],
    defaultViewport: { width, height },
  });
  const tab = await browser.newPage();
  tab.on("console", (m) => console.error(`page ${m.type()}: ${m.text()}`));
  tab.on("pageerror", (e) => console.error("page error:", e.message));
  tab.on("response", (r) => r.status() >= 400 && console.error(`page: ${r.status()} ${r.url()}`));
  console.error(`opening ${url}`);
  await tab.goto(url, { waitUntil: "load", timeout: 120000 });
  const hooks = args
    .flatMap((a, i) => (a === "--at" ? [args[i + 1]] : []))
    .map((h) => [Number(h.slice(0, h.indexOf(":"))), h.slice(h.indexOf(":") + 1)])
    .sort((a, b) => a[0] - b[0]);
  const t0 = Date.now();
  let report = 5;
  while (Date.now() - t0 < waitS * 1000) {
    await new Promise((r) => setTimeout(r, 250));
    const s = (Date.now() - t0) / 1000;
    while (hooks.length > 0 && hooks[0][0] <= s) {
      const [, cmd] = hooks.shift();
      console.error(`at ${s.toFixed(1)} s: ${cmd}: ${execSync(cmd, { encoding: "utf8" }).trim()}`);
    }
    if (s >= report) {
      console.error(`relay: ${relayed} messages from the daemon so far`);
      report += 5;
    }
  }
  if (process.env.SHOOT_DEBUG) {
    console.error(await tab.evaluate(() => JSON.stringify([...document.querySelectorAll("canvas")].map((c) => [c.width, c.height, c.clientWidth, c.clientHeight]))));
  }
  fs.mkdirSync(path.dirname(out), { recursive: true });
  await tab.screenshot({ path: out });
  console.error(`wrote ${out}`);
  await browser.close();
  wss.close();
  server.close();
  process.exit(0);
})().catch((e) => {
  console.error(e);
  process.exit(1);
});
