// Read MCAP files with the TypeScript stack Foxglove is built on: @mcap/core's McapIndexedReader (falling
// back to McapStreamReader for a file without a valid index), zstd from @foxglove/wasm-zstd, protobuf messages
// decoded with protobufjs from the FileDescriptorSet embedded in each schema, JSON messages with JSON.parse.
// Prints one JSON line per file: {path, indexed, messages: {topic: count}, decoded, errors}.
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import zstd from "@foxglove/wasm-zstd";
import protobuf from "protobufjs";
import descriptor from "protobufjs/ext/descriptor/index.js";
import { open, readFile } from "node:fs/promises";

await zstd.isLoaded;
const decompressHandlers = { zstd: (buf, size) => zstd.decompress(buf, Number(size)) };

function decoderFor(schema, encoding) {
  if (encoding === "json") return (data) => JSON.parse(new TextDecoder().decode(data));
  const fds = descriptor.FileDescriptorSet.decode(schema.data);
  const root = protobuf.Root.fromDescriptor(fds);
  const type = root.lookupType(schema.name);
  return (data) => type.toObject(type.decode(data), { longs: Number, defaults: true });
}

for (const path of process.argv.slice(2)) {
  const result = { path, indexed: false, messages: {}, decoded: 0, errors: [] };
  const decoders = new Map();
  const handle = async (schema, channel, message) => {
    result.messages[channel.topic] = (result.messages[channel.topic] ?? 0) + 1;
    try {
      let dec = decoders.get(channel.id);
      if (!dec) { dec = decoderFor(schema, channel.messageEncoding); decoders.set(channel.id, dec); }
      dec(message.data);
      result.decoded += 1;
    } catch (e) {
      if (result.errors.length < 5) result.errors.push(`${channel.topic}: ${e}`);
    }
  };
  try {
    const fh = await open(path, "r");
    const readable = {
      size: async () => BigInt((await fh.stat()).size),
      read: async (offset, length) => {
        const buf = new Uint8Array(Number(length));
        await fh.read(buf, 0, Number(length), Number(offset));
        return buf;
      },
    };
    const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
    result.indexed = true;
    for await (const message of reader.readMessages()) {
      const channel = reader.channelsById.get(message.channelId);
      await handle(reader.schemasById.get(channel.schemaId), channel, message);
    }
    await fh.close();
  } catch (e) {
    result.indexed = false;
    result.messages = {};
    result.decoded = 0;
    const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true });
    stream.append(await readFile(path));
    const schemas = new Map(), channels = new Map();
    try {
      for (let rec; (rec = stream.nextRecord()); ) {
        if (rec.type === "Schema") schemas.set(rec.id, rec);
        else if (rec.type === "Channel") channels.set(rec.id, rec);
        else if (rec.type === "Message") {
          const ch = channels.get(rec.channelId);
          await handle(schemas.get(ch.schemaId), ch, rec);
        }
      }
    } catch (e2) {
      result.errors.push(`stream: ${e2}`);
    }
    result.fallback = String(e).slice(0, 120);
  }
  console.log(JSON.stringify(result));
}
