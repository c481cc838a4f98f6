#!/usr/bin/env node
// Reads an MCAP bag with Foxglove's own readers, for nodes/recorder/tests/visualization.rs.
//
// Usage: node tests/foxglove/read_bag.mjs BAG.mcap OUT.json
//
// - @mcap/core's McapIndexedReader opens the file (magic, footer, summary section and its
//   CRC), then reads every message through the chunk indexes with chunk CRCs validated
//   (zstd chunks through @foxglove/wasm-zstd, as Foxglove decompresses them); the data
//   section CRC that DataEnd records is recomputed here (@foxglove/crc) and compared.
// - @mcap/core's McapStreamReader reads the same file front to back (CRCs validated), as
//   Foxglove reads a file without index: it must find the same messages.
// - Every schema must be `ros2msg`; @foxglove/rosmsg's parse(text, {ros2: true}) parses it,
//   @foxglove/rosmsg2-serialization's MessageReader decodes every message of each channel
//   (every byte used: no trailing bytes), and its MessageWriter encodes the decoded value
//   again, which must give the stored bytes back exactly. Except for a message with a
//   non-ASCII string: @foxglove/cdr 3.5.0's CdrWriter.string (and MessageWriter's size
//   count) take the string's length in UTF-16 code units for its length in UTF-8 bytes, so
//   it writes such a string short and truncated (the reader decodes UTF-8 right). Those are
//   counted in "not_reencoded", not compared.
//
// Writes OUT.json: {"libraries", "profile", "summary_crc", "data_section_crc",
// "channels": [{"topic", "schema", "schema_encoding", "message_encoding", "metadata"}],
// "counts": {topic: n}, "stream_reader_messages", "reencoded", "not_reencoded",
// "messages": [{"topic", "schema",
// "log_time", "publish_time", "value"}]}, each value canonical so that it compares exactly:
// every float as "f64:" and the 16 hex digits of its IEEE 754 double bits (a float32 is
// widened, which is exact), every integer as its decimal text (int64 and uint64 arrive as
// BigInt), booleans and strings as they are, arrays (typed arrays too) as arrays. Prints a
// short summary. Exits 1, naming the file, topic and log time, on any failure.

import { open } from "node:fs/promises";
import { readFileSync, writeFileSync } from "node:fs";

import { crc32 } from "@foxglove/crc";
import { parse } from "@foxglove/rosmsg";
import { MessageReader, MessageWriter } from "@foxglove/rosmsg2-serialization";
import * as zstd from "@foxglove/wasm-zstd";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";

const FLOATS = new Set(["float32", "float64"]);
const INTEGERS = new Set([
  "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64",
]);

function fail(message) {
  console.error(`read_bag.mjs: ${message}`);
  process.exit(1);
}

function version(pkg) {
  const url = new URL(`./node_modules/${pkg}/package.json`, import.meta.url);
  return JSON.parse(readFileSync(url, "utf8")).version;
}

function floatBits(value) {
  const view = new DataView(new ArrayBuffer(8));
  view.setFloat64(0, Number(value));
  return `f64:${view.getBigUint64(0).toString(16).padStart(16, "0")}`;
}

/** The canonical form of one value of primitive or message type `type`. */
function canonical(type, value, types, where) {
  if (FLOATS.has(type)) {
    if (typeof value !== "number") fail(`${where}: ${type} decoded as ${typeof value}`);
    return floatBits(value);
  }
  if (INTEGERS.has(type)) {
    if (typeof value !== "number" && typeof value !== "bigint") {
      fail(`${where}: ${type} decoded as ${typeof value}`);
    }
    return value.toString();
  }
  if (type === "bool") {
    if (typeof value !== "boolean") fail(`${where}: bool decoded as ${typeof value}`);
    return value;
  }
  if (type === "string" || type === "wstring") {
    if (typeof value !== "string") fail(`${where}: string decoded as ${typeof value}`);
    return value;
  }
  if (type === "time" || type === "duration") {
    // builtin_interfaces/Time and Duration, which the ROS 2 parser maps to these.
    return { sec: value.sec.toString(), nanosec: value.nanosec.toString() };
  }
  const definition = types.get(type);
  if (!definition) fail(`${where}: no definition of ${type}`);
  const out = {};
  for (const field of definition.definitions) {
    if (field.isConstant) continue;
    const v = value[field.name];
    const at = `${where}.${field.name}`;
    if (v === undefined) fail(`${at}: missing`);
    if (field.isArray) {
      if (typeof v?.length !== "number") fail(`${at}: not an array`);
      out[field.name] = Array.from(v, (x, i) => canonical(field.type, x, types, `${at}[${i}]`));
    } else {
      out[field.name] = canonical(field.type, v, types, at);
    }
  }
  return out;
}

/** The file as @mcap/core's IReadable. */
async function readable(path) {
  const handle = await open(path, "r");
  const { size } = await handle.stat();
  return {
    handle,
    size: async () => BigInt(size),
    read: async (offset, length) => {
      const buffer = new Uint8Array(Number(length));
      const { bytesRead } = await handle.read(buffer, 0, buffer.length, Number(offset));
      if (bytesRead !== buffer.length) {
        throw new Error(`short read at byte ${offset}: ${bytesRead} of ${length} bytes`);
      }
      return buffer;
    },
  };
}

/** Whether a decoded value holds a string with a character outside ASCII. */
function nonAscii(value) {
  if (typeof value === "string") return /[^\x00-\x7f]/.test(value);
  if (Array.isArray(value)) return value.some(nonAscii);
  if (value !== null && typeof value === "object" && !ArrayBuffer.isView(value)) {
    return Object.values(value).some(nonAscii);
  }
  return false;
}

function same(a, b) {
  return a.length === b.length && a.every((x, i) => x === b[i]);
}

async function main() {
  const [path, outPath] = process.argv.slice(2);
  if (!path || !outPath) fail("usage: node read_bag.mjs BAG.mcap OUT.json");
  await zstd.isLoaded;
  const decompressHandlers = { zstd: (data, size) => zstd.decompress(data, Number(size)) };

  const file = await readable(path);
  let reader;
  try {
    reader = await McapIndexedReader.Initialize({ readable: file, decompressHandlers });
  } catch (err) {
    fail(`${path}: McapIndexedReader cannot open it: ${err.message}`);
  }
  if (reader.footer.summaryCrc === 0) fail(`${path}: the footer has no summary CRC`);
  // DataEnd's CRC covers every byte before the DataEnd record.
  if (reader.dataSectionCrc === undefined) fail(`${path}: DataEnd has no data section CRC`);
  const dataSection = await file.read(0n, reader.dataEndOffset);
  const dataCrc = crc32(dataSection);
  if (dataCrc !== reader.dataSectionCrc) {
    fail(`${path}: data section CRC ${dataCrc}, DataEnd says ${reader.dataSectionCrc}`);
  }

  // Per schema: its parsed definitions, a reader and a writer.
  const codecs = new Map();
  for (const [id, schema] of reader.schemasById) {
    if (schema.encoding !== "ros2msg") {
      fail(`${path}: schema ${id} (${schema.name}) has encoding ${schema.encoding}`);
    }
    const text = new TextDecoder().decode(schema.data);
    let definitions;
    try {
      definitions = parse(text, { ros2: true });
    } catch (err) {
      fail(`${path}: schema ${schema.name} does not parse: ${err.message}`);
    }
    // The first definition is the schema's own type; the others are named.
    const types = new Map(definitions.slice(1).map((d) => [d.name, d]));
    types.set(schema.name, definitions[0]);
    codecs.set(id, {
      name: schema.name,
      types,
      reader: new MessageReader(definitions),
      writer: new MessageWriter(definitions),
    });
  }
  const channels = [];
  for (const channel of reader.channelsById.values()) {
    const codec = codecs.get(channel.schemaId);
    if (!codec) fail(`${path}: channel ${channel.topic} names schema ${channel.schemaId}, not in the summary`);
    if (channel.messageEncoding !== "cdr") {
      fail(`${path}: channel ${channel.topic} has message encoding ${channel.messageEncoding}`);
    }
    channels.push({
      topic: channel.topic,
      schema: codec.name,
      schema_encoding: reader.schemasById.get(channel.schemaId).encoding,
      message_encoding: channel.messageEncoding,
      metadata: Object.fromEntries(channel.metadata),
    });
  }

  const counts = Object.fromEntries(channels.map((c) => [c.topic, 0]));
  const messages = [];
  let reencoded = 0;
  let notReencoded = 0;
  try {
    for await (const message of reader.readMessages({ validateCrcs: true })) {
      const channel = reader.channelsById.get(message.channelId);
      const codec = codecs.get(channel.schemaId);
      const where = `${path}: ${channel.topic} message at log time ${message.logTime}`;
      let decoded;
      try {
        decoded = codec.reader.readMessage(message.data);
      } catch (err) {
        fail(`${where}: does not decode as ${codec.name}: ${err.message}`);
      }
      if (codec.reader.lastReadHadTrailingBytes()) {
        fail(`${where}: ${message.data.length - codec.reader.lastReadByteLength()} bytes left after decoding`);
      }
      if (nonAscii(decoded)) {
        notReencoded += 1;
      } else {
        const again = codec.writer.writeMessage(decoded);
        if (!same(again, message.data)) {
          fail(`${where}: MessageWriter encodes the decoded value as other bytes (${again.length}, stored ${message.data.length})`);
        }
        reencoded += 1;
      }
      counts[channel.topic] += 1;
      messages.push({
        topic: channel.topic,
        schema: codec.name,
        log_time: message.logTime.toString(),
        publish_time: message.publishTime.toString(),
        value: canonical(codec.name, decoded, codec.types, where),
      });
    }
  } catch (err) {
    fail(`${path}: reading the messages: ${err.message}`);
  }

  // Front to back, without the indexes.
  const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  const whole = await file.read(0n, await file.size());
  await file.handle.close();
  stream.append(whole);
  let streamed = 0;
  try {
    for (let record; (record = stream.nextRecord()); ) {
      if (record.type === "Message") streamed += 1;
    }
  } catch (err) {
    fail(`${path}: McapStreamReader: ${err.message}`);
  }
  if (!stream.done()) fail(`${path}: McapStreamReader did not reach the footer`);
  if (streamed !== messages.length) {
    fail(`${path}: McapStreamReader found ${streamed} messages, the indexed reader ${messages.length}`);
  }

  const report = {
    libraries: Object.fromEntries(
      ["@mcap/core", "@foxglove/rosmsg", "@foxglove/rosmsg2-serialization", "@foxglove/wasm-zstd"]
        .map((p) => [p, version(p)]),
    ),
    profile: reader.header.profile,
    summary_crc: reader.footer.summaryCrc,
    data_section_crc: dataCrc,
    channels,
    counts,
    stream_reader_messages: streamed,
    reencoded,
    not_reencoded: notReencoded,
    messages,
  };
  writeFileSync(outPath, JSON.stringify(report));
  console.log(`read ${messages.length} messages on ${channels.length} channels: ${JSON.stringify(counts)}`);
  for (const topic of Object.keys(counts)) {
    const first = messages.find((m) => m.topic === topic);
    if (first) console.log(`${topic} first: ${JSON.stringify(first.value).slice(0, 160)}`);
  }
}

main().catch((err) => fail(err.stack ?? String(err)));
