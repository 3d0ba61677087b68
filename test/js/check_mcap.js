#!/usr/bin/env node
// Reads MCAP files with the TypeScript stack Foxglove reads files with, sharing nothing
// with erm_planner's Python writer: @mcap/core (indexed reader + stream reader),
// @foxglove/rosmsg (schema text -> definitions, ros2 mode) and
// @foxglove/rosmsg2-serialization (CDR decode). For each file it prints one JSON line:
//   {file, profile, schemas: {name: fields}, topics: {topic: count}, decoded, errors: [...],
//    order_violations (messages whose log time is before the previous one's, in file order),
//    sample: {topic: first decoded message, JSON-safe}}
// and exits 1 when any schema fails to parse or any message fails to decode.
"use strict";
const fs = require("fs");
const { McapIndexedReader, McapStreamReader } = require("@mcap/core");
const { parse } = require("@foxglove/rosmsg");
const { MessageReader } = require("@foxglove/rosmsg2-serialization");
const fzstd = require("fzstd");

const decompressHandlers = {
  zstd: (buffer, _size) => fzstd.decompress(buffer),
  "": (buffer) => buffer,
};

function jsonSafe(value) {
  return JSON.parse(JSON.stringify(value, (_k, v) => {
    if (typeof v === "bigint") return v.toString();
    if (ArrayBuffer.isView(v)) return Array.from(v);
    if (typeof v === "number" && !Number.isFinite(v)) return String(v);
    return v;
  }));
}

async function checkFile(path) {
  const out = { file: path, profile: "", schemas: {}, topics: {}, decoded: 0, errors: [],
                order_violations: 0, sample: {} };
  const bytes = fs.readFileSync(path);
  const readable = {
    size: async () => BigInt(bytes.length),
    read: async (offset, size) => bytes.subarray(Number(offset), Number(offset + size)),
  };
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  out.profile = reader.header.profile;
  const readers = new Map();
  for (const [id, schema] of reader.schemasById) {
    try {
      if (schema.encoding !== "ros2msg") throw new Error(`schema encoding ${schema.encoding}`);
      const text = new TextDecoder().decode(schema.data);
      const definitions = parse(text, { ros2: true });
      readers.set(id, new MessageReader(definitions));
      out.schemas[schema.name] = definitions[0].definitions.length;
    } catch (err) {
      out.errors.push(`schema ${schema.name}: ${err.message}`);
    }
  }
  for await (const message of reader.readMessages()) {
    const channel = reader.channelsById.get(message.channelId);
    const topic = channel.topic;
    try {
      if (channel.messageEncoding !== "cdr") throw new Error(`encoding ${channel.messageEncoding}`);
      const messageReader = readers.get(channel.schemaId);
      if (!messageReader) throw new Error("no parsed schema");
      const decoded = messageReader.readMessage(message.data);
      out.topics[topic] = (out.topics[topic] || 0) + 1;
      out.decoded += 1;
      if (!(topic in out.sample)) out.sample[topic] = jsonSafe(decoded);
    } catch (err) {
      if (out.errors.length < 20) out.errors.push(`${topic} @${message.logTime}: ${err.message}`);
    }
  }
  // file order, as `mcap doctor --strict-message-order` checks it
  const stream = new McapStreamReader({ decompressHandlers });
  stream.append(bytes);
  let last = -1n;
  for (let record; (record = stream.nextRecord()); ) {
    if (record.type !== "Message") continue;
    if (record.logTime < last) out.order_violations += 1;
    last = record.logTime;
  }
  return out;
}

(async () => {
  let failed = false;
  for (const path of process.argv.slice(2)) {
    try {
      const result = await checkFile(path);
      failed = failed || result.errors.length > 0;
      process.stdout.write(JSON.stringify(result) + "\n");
    } catch (err) {
      failed = true;
      process.stdout.write(JSON.stringify({ file: path, errors: [String(err.stack || err)] }) + "\n");
    }
  }
  process.exit(failed ? 1 : 0);
})();
