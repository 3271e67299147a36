// Decode every message of an MCAP file the way Foxglove opens it, and print them as JSON.
//
// Usage: node decode.mjs FILE.mcap
//
// As Foxglove does: an indexed read (McapIndexedReader) when the file has chunk indexes and
// channels, else a stream read of the whole file (a file that was not closed cleanly); zstd
// chunks through @foxglove/wasm-zstd; one decoder per channel, built from the channel's schema
// by parse(text, { ros2: true }) of @foxglove/rosmsg and MessageReader of
// @foxglove/rosmsg2-serialization. A channel whose decoder cannot be built, or a message that
// fails to decode, is reported with its error, never skipped. Exit status: 0 when every message
// decoded, 1 otherwise, 2 on bad usage.
//
// Output (stdout): {"indexed": bool, "channels": [{"topic", "schemaName", "schemaEncoding",
// "messageEncoding", "messageCount", "decodedCount", "errors": [...]}], "messages":
// [{"topic", "logTimeNs", "value"}]} in file order. int64 values and log times are decimal
// strings (exact), typed arrays plain arrays, non-finite floats the strings "NaN", "Infinity"
// and "-Infinity".

import { open } from "node:fs/promises";

import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import * as zstd from "@foxglove/wasm-zstd";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";

class FileReadable {
  constructor(handle) {
    this.handle = handle;
  }

  async size() {
    return BigInt((await this.handle.stat()).size);
  }

  async read(offset, length) {
    const buffer = new Uint8Array(Number(length));
    const { bytesRead } = await this.handle.read(buffer, 0, buffer.length, Number(offset));
    if (bytesRead !== buffer.length) {
      throw new Error(`short read: ${bytesRead} of ${length} bytes at ${offset}`);
    }
    return buffer;
  }
}

async function decompressHandlers() {
  await zstd.isLoaded;
  return { zstd: (buffer, size) => zstd.decompress(buffer, Number(size)) };
}

async function indexedReader(readable, handlers) {
  try {
    const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers: handlers });
    return reader.chunkIndexes.length === 0 || reader.channelsById.size === 0 ? undefined : reader;
  } catch {
    return undefined;
  }
}

async function* streamRecords(handle, handlers) {
  const reader = new McapStreamReader({ decompressHandlers: handlers });
  for await (const data of handle.createReadStream({ start: 0, autoClose: false })) {
    reader.append(data);
    for (let record; (record = reader.nextRecord()); ) {
      yield record;
    }
  }
}

function decoderFor(channel, schema) {
  if (channel.messageEncoding !== "cdr" || schema?.encoding !== "ros2msg") {
    throw new Error(
      `message encoding ${channel.messageEncoding} with schema encoding ` +
        `${schema?.encoding} is not ROS 2 (cdr, ros2msg)`,
    );
  }
  const definitions = parse(new TextDecoder().decode(schema.data), { ros2: true });
  const reader = new MessageReader(definitions);
  return (data) => reader.readMessage(data);
}

class Decoder {
  constructor() {
    this.channels = new Map();
    this.messages = [];
  }

  addChannel(channel, schema) {
    if (this.channels.has(channel.id)) {
      return;
    }
    const entry = {
      summary: {
        topic: channel.topic,
        schemaName: schema?.name ?? "",
        schemaEncoding: schema?.encoding ?? "",
        messageEncoding: channel.messageEncoding,
        messageCount: 0,
        decodedCount: 0,
        errors: [],
      },
    };
    try {
      entry.decode = decoderFor(channel, schema);
    } catch (error) {
      entry.summary.errors.push(String(error.message ?? error));
    }
    this.channels.set(channel.id, entry);
  }

  addMessage(message) {
    const entry = this.channels.get(message.channelId);
    if (entry === undefined) {
      throw new Error(`message on unknown channel ${message.channelId}`);
    }
    entry.summary.messageCount += 1;
    if (entry.decode === undefined) {
      return;
    }
    try {
      const value = entry.decode(message.data);
      entry.summary.decodedCount += 1;
      this.messages.push({
        topic: entry.summary.topic,
        logTimeNs: message.logTime,
        value,
      });
    } catch (error) {
      entry.summary.errors.push(String(error.message ?? error));
    }
  }
}

function toJson(_key, value) {
  if (typeof value === "bigint") {
    return value.toString();
  }
  if (ArrayBuffer.isView(value)) {
    return Array.from(value);
  }
  if (typeof value === "number" && !Number.isFinite(value)) {
    return String(value);
  }
  return value;
}

async function main(path) {
  const handle = await open(path, "r");
  const handlers = await decompressHandlers();
  const decoder = new Decoder();
  let indexed = false;
  try {
    const reader = await indexedReader(new FileReadable(handle), handlers);
    if (reader !== undefined) {
      indexed = true;
      for (const channel of reader.channelsById.values()) {
        decoder.addChannel(channel, reader.schemasById.get(channel.schemaId));
      }
      for await (const message of reader.readMessages()) {
        decoder.addMessage(message);
      }
    } else {
      const schemas = new Map();
      for await (const record of streamRecords(handle, handlers)) {
        if (record.type === "Schema") {
          schemas.set(record.id, record);
        } else if (record.type === "Channel") {
          decoder.addChannel(record, schemas.get(record.schemaId));
        } else if (record.type === "Message") {
          decoder.addMessage(record);
        }
      }
    }
  } finally {
    await handle.close();
  }
  const channels = [...decoder.channels.values()].map((entry) => entry.summary);
  process.stdout.write(JSON.stringify({ indexed, channels, messages: decoder.messages }, toJson));
  process.stdout.write("\n");
  const failed = channels.some((c) => c.errors.length > 0 || c.decodedCount !== c.messageCount);
  return failed ? 1 : 0;
}

if (process.argv.length !== 3) {
  process.stderr.write("usage: node decode.mjs FILE.mcap\n");
  process.exit(2);
}
process.exitCode = await main(process.argv[2]);
