// The OpenAPI contract test (ctest openapi_contract; docs/rest-api.md, "The contract"):
//  1. a fleetd with authentication on serves /openapi.json (every route, the token routes too);
//  2. `redocly lint` with the recommended rules (redocly.yaml lists the one rule switched off, and why) finds
//     no error and no warning;
//  3. `openapi-typescript` generates types from it; `tsc --strict` accepts ts/client.ts (submits missions,
//     reads a plan) and rejects each mission body of ts/invalid.ts;
//  4. every answer fleetd gives to a run of requests over every route (a second fleetd, fleetsim's robots
//     carrying the plan out) is validated against the document: the status must be listed for that
//     operation and the body must match its schema (ajv, JSON Schema 2020-12 as OpenAPI 3.1 has it); so must
//     every message of an operator's /ws/events stream during the run (OperatorMessage);
//  5. the JSON examples of docs/mission-format.md (submitted too), docs/world-format.md and docs/rest-api.md,
//     and the files of config/missions and config/worlds, match their schemas.
// Usage: node check.mjs FLEETD FLEETSIM SOURCE_DIR. Ports are ephemeral, on 127.0.0.1; waits are for states,
// with generous bounds only as failure guards. Ends with "N passed, N failed".
import { spawn, spawnSync } from "node:child_process";
import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import { fileURLToPath } from "node:url";

const here = path.dirname(fileURLToPath(import.meta.url));
if (!fs.existsSync(path.join(here, "node_modules/ajv"))) {
  console.error(`tools/openapi has no node_modules: run scripts/install-deps.sh (npm ci in ${here})`);
  process.exit(1);
}
const { default: Ajv2020 } = await import("ajv/dist/2020.js");
const { default: WebSocket } = await import("ws");
const [FLEETD, FLEETSIM, SRC] = process.argv.slice(2);
if (!FLEETD || !FLEETSIM || !SRC) {
  console.error("usage: node check.mjs FLEETD FLEETSIM SOURCE_DIR");
  process.exit(2);
}
const WORLD = path.join(SRC, "config/worlds/paper-6x6.json");
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), "fleetd-openapi-"));
const children = [];
let passed = 0;
let failed = 0;
const ok = (what) => {
  passed++;
  console.log(`ok: ${what}`);
};
const fail = (what, detail) => {
  failed++;
  console.log(`FAIL: ${what}${detail ? "\n  " + String(detail).split("\n").slice(0, 30).join("\n  ") : ""}`);
};
const expect = (cond, what, detail) => (cond ? ok(what) : fail(what, detail));
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

function cleanup() {
  for (const c of children) if (c.exitCode === null) c.kill("SIGKILL");
}
process.on("exit", () => {
  cleanup();
  fs.rmSync(tmp, { recursive: true, force: true });
});

async function startFleetd(name, extra) {
  const dir = path.join(tmp, name);
  fs.mkdirSync(dir);
  const log = path.join(dir, "fleetd.log");
  const out = fs.openSync(log, "w");
  const proc = spawn(FLEETD, ["--listen", "127.0.0.1", "--port", "0", "--db", path.join(dir, "fleetd.db"), "--world", WORLD,
                              "--log-level", "info", ...extra], { stdio: ["ignore", out, out] });
  children.push(proc);
  for (let i = 0; i < 300; i++) {
    const m = /listening on 127\.0\.0\.1:(\d+)/.exec(fs.readFileSync(log, "utf8"));
    if (m) return { proc, dir, log, url: `http://127.0.0.1:${m[1]}` };
    if (proc.exitCode !== null) break;
    await sleep(100);
  }
  console.log(fs.readFileSync(log, "utf8"));
  throw new Error(`fleetd (${name}) did not start`);
}

async function stop(proc) {
  if (proc.exitCode !== null) return;
  const done = new Promise((r) => proc.once("exit", r));
  proc.kill("SIGTERM");
  const guard = setTimeout(() => proc.kill("SIGKILL"), 20000);
  await done;
  clearTimeout(guard);
}

// ---- validation against the document
let doc;
let ajv;
const validators = new Map();
const covered = new Map();  // "get /api/v1/world" -> statuses seen

let inlineIds = new Map();  // an inline schema (JSON text) -> its id under x-inline

function loadDocument(d) {
  doc = d;
  ajv = new Ajv2020({ strict: false, allErrors: true });
  // inline schemas (a bare string for text answers) are reachable under x-inline
  const holder = { $id: "fleetd-openapi", components: d.components, "x-inline": {} };
  const inlines = [];
  for (const p of Object.values(d.paths))
    for (const op of Object.values(p))
      for (const resp of Object.values(op.responses ?? {}))
        for (const media of Object.values(resp.content ?? {}))
          if (media.schema && !media.schema.$ref) inlines.push(media.schema);
  // one inline id per distinct schema, assigned before the holder is added
  const seen = new Map();
  for (const s of inlines) {
    const k = JSON.stringify(s);
    if (!seen.has(k)) {
      seen.set(k, String(seen.size));
      holder["x-inline"][String(seen.size - 1)] = s;
    }
  }
  ajv.addSchema(holder);
  inlineIds = seen;
}

function validateBody(schema, body, what) {
  const id = schema.$ref ?? "#/x-inline/" + inlineIds.get(JSON.stringify(schema));
  if (!validators.has(id)) validators.set(id, ajv.compile({ $ref: "fleetd-openapi" + id }));
  const v = validators.get(id);
  if (v(body)) return true;
  fail(`${what}: body matches ${schema.$ref ?? JSON.stringify(schema)}`,
       ajv.errorsText(v.errors, { separator: "\n" }) + "\nbody: " + JSON.stringify(body).slice(0, 600));
  return false;
}

// Checks one answer against the operation (method, pattern) of the document.
function checkAnswer(method, pattern, status, headers, text, what) {
  const op = doc.paths[pattern]?.[method.toLowerCase()];
  if (!op) return fail(`${what}: ${method} ${pattern} is in the document`);
  const key = `${method.toLowerCase()} ${pattern}`;
  if (!covered.has(key)) covered.set(key, new Set());
  covered.get(key).add(status);
  const resp = op.responses[String(status)];
  if (!resp) return fail(`${what}: status ${status} is listed for ${method} ${pattern}`, text.slice(0, 300));
  for (const h of Object.keys(resp.headers ?? {}))
    if (headers && !headers.get(h)) return fail(`${what}: the documented header ${h} is sent`);
  const type = (headers?.get("content-type") ?? "").split(";")[0].trim();
  if (!resp.content) {
    if (text.length) return fail(`${what}: no body documented for ${status}, got one`, text.slice(0, 200));
    return ok(`${what}: ${status}`);
  }
  const media = resp.content[type];
  if (!media) return fail(`${what}: content type ${type} is documented for ${status}`, Object.keys(resp.content).join(", "));
  let body = text;
  if (type === "application/json") {
    try {
      body = JSON.parse(text);
    } catch (e) {
      return fail(`${what}: JSON body`, e);
    }
  }
  if (validateBody(media.schema, body, `${what} (${status})`)) ok(`${what}: ${status} matches the document`);
}

// A request whose answer is checked against the document.
async function call(ctx, method, pattern, { params = {}, query, body, type, token, what } = {}) {
  const p = pattern.replace(/\{(\w+)\}/g, (_, k) => encodeURIComponent(params[k]));
  const headers = {};
  const t = token === undefined ? ctx.token : token;
  if (t) headers.Authorization = `Bearer ${t}`;
  if (body !== undefined) headers["Content-Type"] = type ?? "application/json";
  const r = await fetch(ctx.url + p + (query ? `?${query}` : ""), {
    method, headers, body: body === undefined ? undefined : typeof body === "string" ? body : JSON.stringify(body),
  });
  const text = await r.text();
  checkAnswer(method, pattern, r.status, r.headers, text, what ?? `${method} ${p}${query ? "?" + query : ""}`);
  let json;
  try {
    json = JSON.parse(text);
  } catch {
    json = undefined;
  }
  return { status: r.status, json, text, headers: r.headers };
}

// An answer for a path or method the document does not have: the Error shape, with the status the document
// lists on the path's operation (405: the path's other methods).
async function callOff(ctx, method, p, listedOn, want, what) {
  const r = await fetch(ctx.url + p, { method, headers: ctx.token ? { Authorization: `Bearer ${ctx.token}` } : {} });
  const text = await r.text();
  expect(r.status === want, `${what}: ${want}`, `got ${r.status}: ${text}`);
  if (listedOn) expect(!!doc.paths[listedOn[1]]?.[listedOn[0]]?.responses[String(want)], `${what}: ${want} listed on ${listedOn.join(" ")}`);
  try {
    validateBody({ $ref: "#/components/schemas/Error" }, JSON.parse(text), what) && ok(`${what}: the Error shape`);
  } catch (e) {
    fail(`${what}: JSON error body`, e);
  }
  return r;
}

function run(cmd, args, opts = {}) {
  const r = spawnSync(cmd, args, { encoding: "utf8", cwd: here, maxBuffer: 64 << 20, ...opts });
  return { code: r.status, out: (r.stdout ?? "") + (r.stderr ?? "") };
}

async function waitFor(what, probe, seconds = 120) {
  for (let i = 0; i < seconds * 5; i++) {
    const v = await probe();
    if (v) return v;
    await sleep(200);
  }
  fail(`${what} (waited ${seconds} s)`);
  return undefined;
}

// ============================================================ 1. the document of a fleetd with authentication
const auth = await startFleetd("auth", []);
const tokenFile = fs.readdirSync(auth.dir).find((f) => f.endsWith(".admin-token"));
const admin = { url: auth.url, token: fs.readFileSync(path.join(auth.dir, tokenFile), "utf8").trim() };
{
  const r = await fetch(auth.url + "/openapi.json", { headers: { Authorization: `Bearer ${admin.token}` } });
  expect(r.status === 200, "GET /openapi.json: 200");
  const d = await r.json();
  expect(d.openapi === "3.1.0", "the document is OpenAPI 3.1.0", d.openapi);
  fs.writeFileSync(path.join(tmp, "openapi.json"), JSON.stringify(d, null, 2));
  loadDocument(d);
}

// ============================================================ 2. lint
{
  const r = run(path.join(here, "node_modules/.bin/redocly"),
                ["lint", "--config", path.join(here, "redocly.yaml"), "--format", "stylish", path.join(tmp, "openapi.json")]);
  expect(r.code === 0, "redocly lint (recommended): no error", r.out);
  expect(!/warning/i.test(r.out.replace(/Deprecation warning[^\n]*/g, "")), "redocly lint (recommended): no warning", r.out);
}

// ============================================================ 3. generated types under tsc --strict
{
  const ts = path.join(tmp, "ts");
  fs.mkdirSync(ts);
  for (const f of ["client.ts", "invalid.ts"]) fs.copyFileSync(path.join(here, "ts", f), path.join(ts, f));
  const g = run(path.join(here, "node_modules/.bin/openapi-typescript"), [path.join(tmp, "openapi.json"), "-o", path.join(ts, "fleetd-api.d.ts")]);
  expect(g.code === 0, "openapi-typescript generates the types", g.out);
  const types = fs.existsSync(path.join(ts, "fleetd-api.d.ts")) ? fs.readFileSync(path.join(ts, "fleetd-api.d.ts"), "utf8") : "";
  expect(!/Record<string, never>/.test(types.split("components: {")[1]?.split("responses: never")[0] ?? "x"),
         "no component schema is Record<string, never>");
  const tsc = path.join(here, "node_modules/.bin/tsc");
  const flags = ["--strict", "--noEmit", "--target", "ES2022", "--module", "ES2022", "--moduleResolution", "bundler", "--lib", "ES2022,DOM"];
  const good = run(tsc, [...flags, path.join(ts, "client.ts")]);
  expect(good.code === 0, "tsc --strict accepts the client that submits missions and reads a plan", good.out);
  const bad = run(tsc, [...flags, path.join(ts, "invalid.ts")]);
  const marked = fs.readFileSync(path.join(ts, "invalid.ts"), "utf8").split("\n")
    .map((l, i) => (l.includes("// INVALID") ? i + 1 : 0)).filter(Boolean);
  const lines = new Set([...bad.out.matchAll(/invalid\.ts\((\d+),\d+\): error/g)].map((m) => Number(m[1])));
  expect(bad.code !== 0, "tsc --strict rejects invalid mission bodies", bad.out);
  for (const l of marked) expect(lines.has(l), `tsc --strict rejects invalid.ts line ${l}`, bad.out);
  expect([...lines].every((l) => marked.includes(l)), "tsc errors only on the lines marked INVALID", bad.out);
}

// ============================================================ 4a. the token routes and authentication answers
{
  await call(admin, "GET", "/healthz", { token: "" , what: "GET /healthz without a token" });
  const r401 = await call(admin, "GET", "/api/v1/world", { token: "", what: "GET /api/v1/world without a token" });
  expect(r401.status === 401, "no token: 401", r401.status);
  await call(admin, "GET", "/api/v1/tokens");
  const made = await call(admin, "POST", "/api/v1/tokens", { body: { name: "viewer1", role: "viewer" } });
  expect(made.status === 201, "a viewer token is issued", made.text);
  const viewer = made.json?.token;
  const r403 = await call(admin, "POST", "/api/v1/missions", { token: viewer, body: { type: "goto", place: "corridor101" },
                                                               what: "POST /api/v1/missions as a viewer" });
  expect(r403.status === 403, "a viewer cannot submit: 403", r403.text);
  const robotTok = await call(admin, "POST", "/api/v1/tokens", { body: { name: "r1", role: "robot", robot: "robot1" } });
  expect(robotTok.status === 201, "a robot token is issued", robotTok.text);
  const dup = await call(admin, "POST", "/api/v1/tokens", { body: { name: "viewer1", role: "viewer" } });
  expect(dup.status === 409, "a token name twice: 409", dup.text);
  const del = await call(admin, "DELETE", "/api/v1/tokens/{name}", { params: { name: "viewer1" } });
  expect(del.status === 204, "a token is revoked: 204", del.text);
  await stop(auth.proc);
}

// ============================================================ 4b. every route of a fleetd whose plan robots carry out
const f = await startFleetd("run", ["--insecure-no-auth", "--heartbeat-timeout-ms", "20000"]);
const c = { url: f.url };
{
  await call(c, "GET", "/healthz");
  await call(c, "GET", "/metrics");
  await call(c, "GET", "/openapi.json");
  const none = await call(c, "GET", "/api/v1/plans/current", { what: "GET /api/v1/plans/current before any plan" });
  expect(none.status === 404, "no plan yet: 404", none.text);
  await call(c, "GET", "/api/v1/plans");
  await call(c, "GET", "/api/v1/plans/{id}", { params: { id: "99" } });

  // the world, each kind of element
  const world = await call(c, "GET", "/api/v1/world");
  for (const kind of ["places", "connections", "robots", "objects"]) await call(c, "GET", `/api/v1/world/${kind}`);
  await call(c, "GET", "/api/v1/world/places/{name}", { params: { name: "corridor101" } });
  await call(c, "GET", "/api/v1/world/places/{name}", { params: { name: "nowhere" } });
  await call(c, "GET", "/api/v1/world/robots/{name}", { params: { name: "robot1" } });
  await call(c, "GET", "/api/v1/world/objects/{name}", { params: { name: "water" } });
  await call(c, "GET", "/api/v1/world/connections/{from}/{to}", { params: { from: "corridor103", to: "corridor101" } });
  const put = await call(c, "PUT", "/api/v1/world", { body: world.json });
  expect(put.status === 200, "PUT /api/v1/world of the same world: 200", put.text);
  const badWorld = await call(c, "PUT", "/api/v1/world", { body: { places: "no" } });
  expect(badWorld.status === 400, "PUT a bad world: 400", badWorld.text);

  const added = await call(c, "POST", "/api/v1/world/places", { body: { name: "spare1", type: "corridor", inside: "area1", position: { x: 1, y: 1 } } });
  expect(added.status === 201, "add a place: 201", added.text);
  const twice = await call(c, "POST", "/api/v1/world/places", { body: { name: "spare1", type: "corridor", inside: "area1" } });
  expect(twice.status === 409, "add it again: 409", twice.text);
  const patched = await call(c, "PATCH", "/api/v1/world/places/{name}", { params: { name: "spare1" }, body: { position: { x: 2, y: 2 } },
                                                                            type: "application/merge-patch+json" });
  expect(patched.status === 200 && patched.json?.position?.x === 2, "merge-patch a place (application/merge-patch+json): 200", patched.text);
  await call(c, "POST", "/api/v1/world/connections", { body: { from: "spare1", to: "corridor101", distance: 1.5 } });
  await call(c, "PATCH", "/api/v1/world/connections/{from}/{to}", { params: { from: "spare1", to: "corridor101" }, body: { distance: 2 } });
  const inUse = await call(c, "DELETE", "/api/v1/world/places/{name}", { params: { name: "spare1" } });
  expect(inUse.status === 409, "remove a place a connection uses: 409", inUse.text);
  await call(c, "DELETE", "/api/v1/world/connections/{from}/{to}", { params: { from: "corridor101", to: "spare1" } });
  const gone = await call(c, "DELETE", "/api/v1/world/places/{name}", { params: { name: "spare1" } });
  expect(gone.status === 204, "remove the place: 204", gone.text);
  await call(c, "POST", "/api/v1/world/objects", { body: { name: "parcel1", class: "box", place: "corridor102" } });
  await call(c, "PATCH", "/api/v1/world/objects/{name}", { params: { name: "parcel1" }, body: { place: "corridor104" } });
  await call(c, "DELETE", "/api/v1/world/objects/{name}", { params: { name: "parcel1" } });
  await call(c, "PATCH", "/api/v1/world/robots/{name}", { params: { name: "robot3" }, body: { speed: 1.0 } });
  await call(c, "POST", "/api/v1/world/robots", { body: { name: "robot1", place: "corridor101" } });  // 409
  const r4 = await call(c, "POST", "/api/v1/world/robots", { body: { name: "robot4", place: "corridor105" } });
  expect(r4.status === 201, "add a robot: 201", r4.text);
  const r4gone = await call(c, "DELETE", "/api/v1/world/robots/{name}", { params: { name: "robot4" } });
  expect(r4gone.status === 204, "remove it: 204", r4gone.text);

  // block and unblock: the body is optional
  const b1 = await call(c, "POST", "/api/v1/world/places/{name}/block", { params: { name: "corridor3501" }, body: { expires_in_s: 600 } });
  expect(b1.status === 200 && b1.json?.blocked === true, "block a place with {expires_in_s}: 200, blocked", b1.text);
  const b2 = await call(c, "POST", "/api/v1/world/connections/{from}/{to}/block", { params: { from: "corridor3501", to: "corridor3503" } });
  expect(b2.status === 200 && b2.json?.blocked === true, "block a connection without a body: 200", b2.text);
  const b3 = await call(c, "POST", "/api/v1/world/places/{name}/block", { params: { name: "corridor3501" }, body: { expires: 1 } });
  expect(b3.status === 400, "block with an unknown field: 400", b3.text);
  await call(c, "POST", "/api/v1/world/places/{name}/unblock", { params: { name: "corridor3501" } });
  await call(c, "POST", "/api/v1/world/connections/{from}/{to}/unblock", { params: { from: "corridor3501", to: "corridor3503" } });

  // errors the document lists on every operation
  await callOff(c, "GET", "/api/v1/nothing", null, 404, "an unknown path");
  const r405 = await callOff(c, "DELETE", "/healthz", ["get", "/healthz"], 405, "DELETE /healthz");
  expect(!!r405.headers.get("allow"), "405 carries Allow");
  const r426 = await call(c, "GET", "/ws/events", { what: "a plain GET on /ws/events" });
  expect(r426.status === 426 && r426.headers.get("upgrade") === "websocket", "426 with Upgrade: websocket", r426.status);
  await call(c, "GET", "/ws/robots/{robot_id}", { params: { robot_id: "robot1" }, what: "a plain GET on /ws/robots/robot1" });
  const r415 = await call(c, "POST", "/api/v1/missions", { body: "type=goto", type: "application/x-www-form-urlencoded" });
  expect(r415.status === 415, "a form post: 415", r415.text);
  const r400 = await call(c, "POST", "/api/v1/missions", { body: "{" });
  expect(r400.status === 400, "a body that is not JSON: 400", r400.text);

  // missions of every type
  const bad = await call(c, "POST", "/api/v1/missions", { body: { type: "goto", place: "nowhere" } });
  expect(bad.status === 400 && bad.json?.error?.field === "place", "a mission to an unknown place: 400 naming the field", bad.text);
  const batch = [
    { id: "deliver-water", type: "delivery", object: "water", target: "corridor2101" },
    { id: "deliver-drink", type: "delivery", object: "drink", target: "corridor2403", priority: 1 },
    { id: "guide-1", type: "guidance", from: "corridor1303", to: "corridor1503" },
    { id: "watch-1", type: "surveillance", place: "corridor2203", duration_s: 2 },
    { id: "patrol-1", type: "patrol", places: ["corridor1603", "corridor1803"], rounds: 1 },
    { id: "charge-1", type: "charging", duration_s: 1, robot: "robot2" },
    { id: "goto-1", type: "goto", place: "corridor3605" },
  ];
  const created = await call(c, "POST", "/api/v1/missions", { body: { missions: batch } });
  expect(created.status === 201 && created.json?.missions?.length === batch.length, "submit one mission of each type: 201", created.text);
  const again = await call(c, "POST", "/api/v1/missions", { body: batch[0] });
  expect(again.status === 409, "an id twice: 409", again.text);
  const cancelMe = await call(c, "POST", "/api/v1/missions", { body: { id: "cancel-me", type: "goto", place: "corridor101" } });
  expect(cancelMe.status === 201, "submit one to cancel", cancelMe.text);
  const cancelled = await call(c, "POST", "/api/v1/missions/{id}/cancel", { params: { id: "cancel-me" } });
  expect(cancelled.status === 200 && cancelled.json?.status === "cancelled", "cancel it: 200 cancelled", cancelled.text);
  const again2 = await call(c, "POST", "/api/v1/missions/{id}/cancel", { params: { id: "cancel-me" } });
  expect(again2.status === 409, "cancel it again: 409", again2.text);
  await call(c, "GET", "/api/v1/missions");
  await call(c, "GET", "/api/v1/missions", { query: "status=cancelled&limit=5" });
  await call(c, "GET", "/api/v1/missions", { query: "status=nonsense" });
  await call(c, "GET", "/api/v1/missions/{id}", { params: { id: "deliver-water" } });
  await call(c, "GET", "/api/v1/missions/{id}", { params: { id: "no-such" } });

  // the plan, before robots connect
  const plan = await waitFor("a plan is made", async () => {
    const r = await call(c, "GET", "/api/v1/plans/current", { what: "GET /api/v1/plans/current (waiting for the plan)" });
    return r.status === 200 ? r.json : undefined;
  });
  if (plan) {
    expect(plan.execution === "waiting", "a plan no robot has started is waiting", plan.execution);
    const first = plan.robots[0]?.actions[0];
    expect(first && first.id === `${plan.id}.${first.seq}` && typeof first.action === "string" && first.args,
           "a plan's action has the robot protocol's id, action and args", JSON.stringify(first));
    await call(c, "GET", "/api/v1/plans/{id}", { params: { id: String(plan.id) } });
    await call(c, "GET", "/api/v1/plans/{id}", { params: { id: String(plan.id) }, query: "format=pddl" });
    await call(c, "GET", "/api/v1/plans/current", { query: "format=yaml" });
    await call(c, "GET", "/api/v1/plans", { query: "limit=5" });
    const m = await call(c, "GET", "/api/v1/missions/{id}", { params: { id: "deliver-water" } });
    const given = plan.missions.find((x) => x.id === "deliver-water")?.robot;
    expect(m.json?.assigned_robot === given && given, "a planned mission shows the robot its plan gave it", `${m.json?.assigned_robot} vs ${given}`);
  }
  await call(c, "GET", "/api/v1/robots");
  await call(c, "GET", "/api/v1/robots/{id}", { params: { id: "robot1" } });
  await call(c, "GET", "/api/v1/robots/{id}", { params: { id: "robot9" } });
  const paused = await call(c, "POST", "/api/v1/robots/{id}/pause", { params: { id: "robot3" } });
  expect(paused.json?.status === "paused", "pause a robot", paused.text);
  await call(c, "POST", "/api/v1/robots/{id}/resume", { params: { id: "robot3" } });
  await call(c, "POST", "/api/v1/fleet/pause");
  await call(c, "POST", "/api/v1/fleet/resume");
  const edit = await call(c, "POST", "/api/v1/world/objects", { body: { name: "parcel2", class: "box", place: "corridor102" } });
  expect(edit.status === 409, "a world edit while a plan runs: 409", edit.text);

  // an operator's event stream while robots carry it out: every message must match OperatorMessage
  const streamed = [];
  const ws = new WebSocket(f.url.replace("http:", "ws:") + "/ws/events");
  ws.on("message", (m) => streamed.push(String(m)));
  await waitFor("the event stream opens with its snapshot", async () => streamed.length > 0, 30);

  // robots carry it out
  const simLog = fs.openSync(path.join(tmp, "fleetsim.log"), "w");
  // robot1 reports its path blocked part way: action_failed, world_changed and a group re-plan are streamed too
  const sim = spawn(FLEETSIM, ["--server", f.url, "--speedup", "40", "--quiet", "--timeout", "300", "--block", "robot1@40%"],
                    { stdio: ["ignore", simLog, simLog] });
  children.push(sim);
  const executing = await waitFor("the plan executes", async () => {
    const r = await call(c, "GET", "/api/v1/plans/current", { what: "GET /api/v1/plans/current (executing)" });
    return r.json?.execution === "executing" ? r.json : undefined;
  });
  if (executing) ok("a plan whose actions run is executing");
  const busy = await waitFor("a robot has a current action", async () => {
    const r = await call(c, "GET", "/api/v1/robots", { what: "GET /api/v1/robots (busy)" });
    return r.json?.robots?.find((x) => x.current_action);
  });
  if (busy) ok(`robot ${busy.name} shows its current action ${busy.current_action.id}`);
  const rp = await call(c, "POST", "/api/v1/plans/replan");
  expect(rp.status === 202, "an operator's re-plan: 202", rp.text);
  const done = await waitFor("every mission ends", async () => {
    const r = await call(c, "GET", "/api/v1/missions", { what: "GET /api/v1/missions (until every mission ends)" });
    const ms = r.json?.missions ?? [];
    return ms.length && ms.every((x) => ["completed", "failed", "cancelled"].includes(x.status)) ? ms : undefined;
  }, 240);
  if (done) {
    const completed = done.filter((x) => x.status === "completed");
    expect(completed.length === batch.length, "every mission of the batch completed",
           JSON.stringify(done.map((x) => [x.id, x.status, x.reason])));
    expect(completed.every((x) => typeof x.assigned_robot === "string"), "each completed mission names its robot",
           JSON.stringify(completed.map((x) => [x.id, x.assigned_robot])));
    const cur = await waitFor("the current plan is completed", async () => {
      const r = await call(c, "GET", "/api/v1/plans/current", { what: "GET /api/v1/plans/current (completed)" });
      return r.json?.execution === "completed" ? r.json : undefined;
    });
    if (cur) ok(`plan ${cur.id} is completed`);
    const hist = await call(c, "GET", "/api/v1/plans", { query: "limit=50" });
    const older = (hist.json?.plans ?? []).filter((p) => p.superseded_by !== null);
    expect(older.every((p) => p.execution === "superseded"), "replaced plans say superseded",
           JSON.stringify((hist.json?.plans ?? []).map((p) => [p.id, p.execution, p.superseded_by])));
  }
  ws.close();
  {
    const kinds = new Set();
    let bad = 0;
    for (const [i, text] of streamed.entries()) {
      const m = JSON.parse(text);
      if (i === 0) expect(m.type === "snapshot", "the event stream starts with a snapshot", text.slice(0, 200));
      if (m.kind) kinds.add(m.kind);
      if (!validateBody({ $ref: "#/components/schemas/OperatorMessage" }, m, `/ws/events message ${i}`)) bad++;
    }
    expect(streamed.length > 1 && bad === 0, `every /ws/events message (${streamed.length}) matches OperatorMessage`);
    for (const k of ["action_released", "action_started", "action_completed", "action_failed", "mission_status", "replan",
                     "world_changed", "plan_created"])
      expect(kinds.has(k), `the event stream carried ${k}`, [...kinds].join(", "));
  }
  const idle = await call(c, "POST", "/api/v1/plans/replan", { what: "POST /api/v1/plans/replan with nothing executing" });
  expect(idle.json?.requested === false, "a re-plan with nothing executing is not requested", idle.text);
  await call(c, "GET", "/api/v1/robots");
  await call(c, "GET", "/healthz");
  await stop(sim);
  await stop(f.proc);
}

// ============================================================ 5. the docs' JSON examples and the shipped files
// Each ```json block of docs/mission-format.md is a mission document fleetd takes (validated, then submitted
// to a fresh fleetd: 201); the world example of docs/world-format.md and the error example of
// docs/rest-api.md match their schemas; config/missions and config/worlds match MissionSubmission and World.
{
  const blocks = (file) => [...fs.readFileSync(path.join(SRC, file), "utf8").matchAll(/```json\n([\s\S]*?)```/g)].map((m) => m[1]);
  const asSchema = (name, value, what) => {
    if (validateBody({ $ref: `#/components/schemas/${name}` }, value, what)) ok(`${what} matches ${name}`);
  };
  const docsRun = await startFleetd("docs", ["--insecure-no-auth"]);
  const d = { url: docsRun.url };
  const missionBlocks = blocks("docs/mission-format.md");
  expect(missionBlocks.length > 0, "docs/mission-format.md has JSON examples");
  for (const [i, b] of missionBlocks.entries()) {
    const value = JSON.parse(b);
    asSchema("MissionSubmission", value, `docs/mission-format.md example ${i + 1}`);
    const r = await call(d, "POST", "/api/v1/missions", { body: value, what: `docs/mission-format.md example ${i + 1} submitted` });
    expect(r.status === 201, `docs/mission-format.md example ${i + 1} is taken: 201`, r.text);
  }
  // the inline one-liners of the "A document is any of" list
  const inlineDocs = [...fs.readFileSync(path.join(SRC, "docs/mission-format.md"), "utf8").matchAll(/one mission object: `(\{[^`]*\})`/g)];
  for (const m of inlineDocs) asSchema("MissionSubmission", JSON.parse(m[1]), "docs/mission-format.md's one-mission example");
  await stop(docsRun.proc);
  for (const [i, b] of blocks("docs/world-format.md").entries()) asSchema("World", JSON.parse(b), `docs/world-format.md example ${i + 1}`);
  for (const [i, b] of blocks("docs/rest-api.md").entries()) asSchema("Error", JSON.parse(b), `docs/rest-api.md example ${i + 1}`);
  for (const f of fs.readdirSync(path.join(SRC, "config/missions")))
    asSchema("MissionSubmission", JSON.parse(fs.readFileSync(path.join(SRC, "config/missions", f), "utf8")), `config/missions/${f}`);
  for (const f of fs.readdirSync(path.join(SRC, "config/worlds")))
    asSchema("World", JSON.parse(fs.readFileSync(path.join(SRC, "config/worlds", f), "utf8")), `config/worlds/${f}`);
}

// ============================================================ coverage
{
  let ops = 0;
  const missing = [];
  for (const [p, item] of Object.entries(doc.paths))
    for (const m of Object.keys(item)) {
      ops++;
      if (!covered.has(`${m} ${p}`)) missing.push(`${m.toUpperCase()} ${p}`);
    }
  expect(missing.length === 0, `every operation of the document was answered and checked (${ops - missing.length}/${ops})`, missing.join("\n"));
  let answers = 0;
  for (const s of covered.values()) answers += s.size;
  console.log(`checked ${answers} (operation, status) pairs over ${covered.size} operations`);
}
console.log(`${passed} passed, ${failed} failed`);
process.exitCode = failed ? 1 : 0;
