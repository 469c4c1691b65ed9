// Reads a usm MCAP file with Foxglove's own reader (@mcap/core, with the
// decompressors of @mcap/support), validates every message against its
// channel's JSON schema (ajv) and every well-known-schema message against
// @foxglove/schemas, checks that usm's embedded copies of those schemas are
// exactly the package's, and that every topic and field the Foxglove layout
// names exists in the file. Exits 1 on any mismatch.
//
// usage: node validate-mcap.mjs FILE.mcap LAYOUT.json SCHEMA_DIR
import { readFileSync, readdirSync } from "node:fs";
import { join } from "node:path";
import { McapStreamReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";
import AjvModule from "ajv";
const Ajv = AjvModule.default ?? AjvModule;
import foxgloveModule from "@foxglove/schemas/jsonschema.js";
const foxglove = foxgloveModule;

const [file, layoutPath, schemaDir] = process.argv.slice(2);
if (!file || !layoutPath || !schemaDir) {
  console.error("usage: node validate-mcap.mjs FILE.mcap LAYOUT.json SCHEMA_DIR");
  process.exit(2);
}
const failures = [];
const fail = (m) => {
  if (failures.length < 50) console.error(`validate-mcap: ${m}`);
  failures.push(m);
};

// usm's embedded Foxglove schemas are the package's, key for key.
const canonical = (v) =>
  Array.isArray(v)
    ? v.map(canonical)
    : v && typeof v === "object"
      ? Object.fromEntries(Object.keys(v).sort().map((k) => [k, canonical(v[k])]))
      : v;
for (const f of readdirSync(schemaDir).filter((f) => f.startsWith("foxglove."))) {
  const name = f.replace(/^foxglove\./, "").replace(/\.json$/, "");
  const ours = JSON.parse(readFileSync(join(schemaDir, f), "utf8"));
  if (!foxglove[name]) fail(`${f}: @foxglove/schemas has no ${name}`);
  else if (JSON.stringify(canonical(ours)) !== JSON.stringify(canonical(foxglove[name])))
    fail(`${f} differs from @foxglove/schemas' ${name}`);
}

const ajv = new Ajv({ allErrors: true, strict: false });
const wellKnown = new Map();
const reader = new McapStreamReader({ decompressHandlers: await loadDecompressHandlers() });
reader.append(new Uint8Array(readFileSync(file)));
const schemas = new Map();
const channels = new Map();
const firstMessage = new Map();
const counts = new Map();
let messages = 0;
let record;
while ((record = reader.nextRecord())) {
  if (record.type === "Schema") {
    if (record.encoding !== "jsonschema") fail(`schema ${record.name}: encoding ${record.encoding}`);
    const text = new TextDecoder().decode(record.data);
    schemas.set(record.id, { name: record.name, validate: ajv.compile(JSON.parse(text)) });
  } else if (record.type === "Channel") {
    if (record.messageEncoding !== "json") fail(`${record.topic}: message encoding ${record.messageEncoding}`);
    const schema = schemas.get(record.schemaId);
    if (!schema) fail(`${record.topic}: schema ${record.schemaId} not before its channel`);
    channels.set(record.id, { topic: record.topic, schema });
  } else if (record.type === "Message") {
    const ch = channels.get(record.channelId);
    if (!ch) {
      fail(`message on unknown channel ${record.channelId}`);
      continue;
    }
    messages++;
    counts.set(ch.topic, (counts.get(ch.topic) ?? 0) + 1);
    let value;
    try {
      value = JSON.parse(new TextDecoder().decode(record.data));
    } catch (e) {
      fail(`${ch.topic} at ${record.logTime}: not JSON (${e.message})`);
      continue;
    }
    if (!firstMessage.has(ch.topic)) firstMessage.set(ch.topic, value);
    if (!ch.schema.validate(value))
      fail(`${ch.topic} at ${record.logTime}: ${ajv.errorsText(ch.schema.validate.errors)}`);
    if (ch.schema.name.startsWith("foxglove.")) {
      const name = ch.schema.name.slice("foxglove.".length);
      if (!wellKnown.has(name)) {
        if (!foxglove[name]) fail(`${ch.topic}: ${ch.schema.name} is not a Foxglove schema`);
        wellKnown.set(name, ajv.compile(foxglove[name]));
      }
      const v = wellKnown.get(name);
      if (!v(value)) fail(`${ch.topic} at ${record.logTime}: @foxglove/schemas: ${ajv.errorsText(v.errors)}`);
    }
  }
}
if (!reader.done()) fail("the file ends inside a record");

// The layout names only recorded topics and fields (a topic may have no
// messages, like /events in a run without topology changes, but its channel).
const topics = new Set([...channels.values()].map((c) => c.topic));
const layout = JSON.parse(readFileSync(layoutPath, "utf8"));
const field = (topic, path) => {
  const m = firstMessage.get(topic);
  if (m === undefined) return fail(`layout: topic ${topic} not in the file`);
  let v = m;
  for (const part of path.split(".")) {
    const [, name, index] = part.match(/^([^[]+)(?:\[(\d+)\])?$/) ?? [];
    v = v?.[name];
    if (index !== undefined) v = Array.isArray(v) ? v[Number(index)] : undefined;
  }
  if (typeof v !== "number") fail(`layout: ${topic}.${path} is not a recorded number`);
};
for (const [id, cfg] of Object.entries(layout.configById)) {
  if (id.startsWith("Plot!"))
    for (const p of cfg.paths) {
      const dot = p.value.indexOf(".", 1);
      field(p.value.slice(0, dot), p.value.slice(dot + 1));
    }
  else if (id.startsWith("RawMessages!") && !topics.has(cfg.topicPath)) fail(`layout ${id}: ${cfg.topicPath} not in the file`);
  else if (id.startsWith("RosOut!") && !topics.has(cfg.topicToRender)) fail(`layout ${id}: ${cfg.topicToRender} not in the file`);
  else if (id.startsWith("3D!"))
    for (const t of Object.keys(cfg.topics ?? {})) if (!counts.has(t)) fail(`layout ${id}: ${t} has no messages in the file`);
}

if (failures.length) {
  console.error(`validate-mcap: ${failures.length} problems in ${file}`);
  process.exit(1);
}
console.log(
  `validate-mcap: ${file}: ${messages} messages on ${channels.size} channels valid against their schemas ` +
    `(${[...wellKnown.keys()].map((n) => "foxglove." + n).join(", ")} also against @foxglove/schemas); layout matches`,
);
