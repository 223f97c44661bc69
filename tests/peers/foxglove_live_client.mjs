// An independent Foxglove WebSocket client for the live-view tests (tests/cli_live.rs).
//
//   node foxglove_live_client.mjs URL MODE [--close-after N] [--garbage] [--timeout-s S]
//
// MODE `websocket.v1`: @foxglove/ws-protocol's FoxgloveClient over the `ws` package, offering
// `foxglove.websocket.v1` (what Lichtblick uses). MODE `sdk.v1`: the `ws` package alone,
// offering `foxglove.sdk.v1` (the Foxglove SDK's name), parsing the ops and frames by hand.
// Either way it subscribes to every advertised channel and decodes what arrives:
// `/control/cycle` as JSON, `/ft/raw` and `/ft/compensated` as CDR WrenchStamped. When the
// server closes the connection (the run ended), it prints one JSON summary line on stdout and
// exits 0. `--close-after N` closes after N cycle messages (a viewer leaving mid-run);
// `--garbage` sends a message that is not a protocol op after subscribing and expects the
// server to close. Any protocol surprise, or the timeout, exits 1 with the reason on stderr.

import WebSocket from "ws";
import wsProtocol from "@foxglove/ws-protocol";

const { FoxgloveClient } = wsProtocol; // a CommonJS package: named exports via the default

const [url, mode, ...rest] = process.argv.slice(2);
if (!url || !["websocket.v1", "sdk.v1"].includes(mode)) {
  console.error("usage: foxglove_live_client.mjs URL websocket.v1|sdk.v1 [--close-after N] [--garbage] [--timeout-s S]");
  process.exit(2);
}
const flag = (name) => rest.indexOf(name);
const closeAfter = flag("--close-after") >= 0 ? Number(rest[flag("--close-after") + 1]) : Infinity;
const garbage = flag("--garbage") >= 0;
const timeoutS = flag("--timeout-s") >= 0 ? Number(rest[flag("--timeout-s") + 1]) : 120;

const fail = (why) => {
  console.error(`foxglove_live_client (${mode}): ${why}`);
  process.exit(1);
};
setTimeout(() => fail(`no end of run within ${timeoutS} s`), timeoutS * 1000).unref();

const summary = {
  mode,
  subprotocol: null,
  server_name: null,
  topics: [],
  counts: {},
  cycles: [],
  wrench_mismatches: 0,
  ft_frame_ids: [],
  closed_by_client: false,
  close_code: null,
  statuses: [],
};
const channels = new Map(); // channel id -> channel
const subscriptions = new Map(); // subscription id -> channel
const rawWrenches = []; // /ft/raw, in arrival order
const cycleWrenches = []; // /control/cycle's wrench_raw_in_sensor, in arrival order
const decoder = new TextDecoder();

// geometry_msgs/msg/WrenchStamped, CDR little-endian: encapsulation (4), stamp (8),
// frame_id (u32 length with NUL, bytes), pad to 8 after the encapsulation, six f64.
function decodeWrench(view) {
  if (view.getUint8(1) !== 0x01) fail("a wrench message is not CDR_LE");
  const len = view.getUint32(12, true);
  const frameId = decoder.decode(new Uint8Array(view.buffer, view.byteOffset + 16, len - 1));
  let offset = 16 + len - 4;
  offset = 4 + Math.ceil(offset / 8) * 8;
  const w = [];
  for (let i = 0; i < 6; i++) w.push(view.getFloat64(offset + 8 * i, true));
  if (offset + 48 !== view.byteLength) fail(`wrench message of ${view.byteLength} bytes, expected ${offset + 48}`);
  return { frameId, w };
}

let client = null;
let ws = null;
function onMessage(subscriptionId, data) {
  const channel = subscriptions.get(subscriptionId);
  if (!channel) fail(`message for unknown subscription ${subscriptionId}`);
  summary.counts[channel.topic] = (summary.counts[channel.topic] ?? 0) + 1;
  if (channel.topic === "/control/cycle") {
    const rec = JSON.parse(decoder.decode(data));
    summary.cycles.push(rec.cycle);
    cycleWrenches.push(rec.wrench_raw_in_sensor);
    if (summary.cycles.length >= closeAfter && !summary.closed_by_client) {
      summary.closed_by_client = true;
      (client ?? ws).close();
    }
  } else if (channel.topic === "/ft/raw" || channel.topic === "/ft/compensated") {
    const { frameId, w } = decodeWrench(data);
    if (!summary.ft_frame_ids.includes(frameId)) summary.ft_frame_ids.push(frameId);
    if (channel.topic === "/ft/raw") rawWrenches.push(w);
  }
}

function onAdvertise(advertised, subscribe) {
  for (const c of advertised) {
    channels.set(c.id, c);
    summary.topics.push(c.topic);
    const id = subscribe(c.id);
    subscriptions.set(id, c);
  }
  if (garbage) (client ? ws : ws).send("\u0000 this is not a Foxglove op {");
}

function finish(code) {
  summary.close_code = code;
  // Each cycle's /ft/raw carries the same wrench as its /control/cycle record.
  const n = Math.min(rawWrenches.length, cycleWrenches.length);
  for (let i = 0; i < n; i++) {
    const a = rawWrenches[i];
    const b = cycleWrenches[i];
    if (a.some((v, k) => !(v === b[k] || (Number.isNaN(v) && b[k] === null)))) summary.wrench_mismatches++;
  }
  console.log(JSON.stringify(summary));
  process.exit(0);
}

if (mode === "websocket.v1") {
  ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
  client = new FoxgloveClient({ ws });
  client.on("open", () => (summary.subprotocol = ws.protocol));
  client.on("error", (e) => fail(`client error: ${e?.message ?? e}`));
  client.on("serverInfo", (info) => (summary.server_name = info.name));
  client.on("status", (s) => summary.statuses.push(s.message));
  client.on("advertise", (advertised) => onAdvertise(advertised, (id) => client.subscribe(id)));
  client.on("message", ({ subscriptionId, data }) => onMessage(subscriptionId, data));
  client.on("close", (event) => finish(event.code));
} else {
  ws = new WebSocket(url, ["foxglove.sdk.v1"]);
  ws.binaryType = "arraybuffer";
  let nextSub = 0;
  ws.on("open", () => (summary.subprotocol = ws.protocol));
  ws.on("error", (e) => fail(`ws error: ${e.message}`));
  ws.on("message", (data, isBinary) => {
    if (isBinary) {
      const view = new DataView(data);
      if (view.getUint8(0) !== 1) fail(`binary opcode ${view.getUint8(0)}`);
      const sub = view.getUint32(1, true);
      onMessage(sub, new DataView(data, 13));
      return;
    }
    const op = JSON.parse(data.toString());
    if (op.op === "serverInfo") summary.server_name = op.name;
    else if (op.op === "status") summary.statuses.push(op.message);
    else if (op.op === "advertise")
      onAdvertise(op.channels, (channelId) => {
        const id = nextSub++;
        ws.send(JSON.stringify({ op: "subscribe", subscriptions: [{ id, channelId }] }));
        return id;
      });
    else fail(`unexpected op ${op.op}`);
  });
  ws.on("close", (code) => finish(code));
}
