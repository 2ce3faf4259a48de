// Reads a bag the way Foxglove does: @mcap/core's indexed reader (CRCs checked, zstd/lz4 through
// @mcap/support), each channel's ros2msg schema parsed by @foxglove/rosmsg, every message decoded
// by @foxglove/rosmsg2-serialization.  Prints one JSON summary line; exits 2 with one error line.
//   node tools/foxglove_check/check_bag.mjs BAG_DIR_OR_MCAP
import { open, readdir, stat } from "node:fs/promises";
import path from "node:path";
import { McapIndexedReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";

function fail(message) {
  console.error(`error: ${message}`);
  process.exit(2);
}

async function mcapPath(arg) {
  const info = await stat(arg).catch(() => fail(`${arg}: no such file or directory`));
  if (!info.isDirectory()) return arg;
  const files = (await readdir(arg)).filter((f) => f.endsWith(".mcap")).sort();
  if (files.length !== 1) fail(`${arg}: expected one .mcap file, found ${files.length}`);
  return path.join(arg, files[0]);
}

async function main() {
  if (process.argv.length !== 3) fail("usage: check_bag.mjs BAG_DIR_OR_MCAP");
  const file = await mcapPath(process.argv[2]);
  const handle = await open(file, "r");
  const readable = {
    size: async () => BigInt((await handle.stat()).size),
    read: async (offset, length) => {
      const buf = new Uint8Array(Number(length));
      const { bytesRead } = await handle.read(buf, 0, Number(length), Number(offset));
      if (bytesRead !== Number(length)) throw new Error(`short read at ${offset}`);
      return buf;
    },
  };
  let reader;
  try {
    reader = await McapIndexedReader.Initialize({ readable, decompressHandlers: await loadDecompressHandlers() });
  } catch (err) {
    fail(`${file}: not readable as MCAP (${err.message})`);
  }
  if (reader.header.profile !== "ros2") fail(`${file}: profile '${reader.header.profile}', expected 'ros2'`);
  const decoders = new Map();
  const channels = {};
  for (const [id, channel] of reader.channelsById) {
    const schema = reader.schemasById.get(channel.schemaId);
    if (!schema || schema.encoding !== "ros2msg" || channel.messageEncoding !== "cdr") {
      fail(`${file}: channel ${channel.topic}: schema ${schema?.encoding} / messages ${channel.messageEncoding}, expected ros2msg / cdr`);
    }
    if (!channel.metadata.has("offered_qos_profiles")) fail(`${file}: channel ${channel.topic}: no offered_qos_profiles`);
    const text = new TextDecoder().decode(schema.data);
    try {
      decoders.set(id, new MessageReader(parse(text, { ros2: true })));
    } catch (err) {
      fail(`${file}: channel ${channel.topic}: schema ${schema.name} does not parse (${err.message})`);
    }
    channels[channel.topic] = 0;
  }
  let messages = 0;
  try {
    for await (const message of reader.readMessages()) {
      const channel = reader.channelsById.get(message.channelId);
      const decoder = decoders.get(message.channelId);
      try {
        decoder.readMessage(message.data);
      } catch (err) {
        fail(`${file}: ${channel.topic}: message at log time ${message.logTime} does not decode (${err.message})`);
      }
      // Up to 3 trailing bytes are CDR's padding of the payload to a multiple of 4 (a message that ends
      // in a bool, as visualization_msgs/Marker does); more means the schema describes less than was sent.
      if (message.data.length - decoder.lastReadByteLength() >= 4) {
        fail(`${file}: ${channel.topic}: message at log time ${message.logTime} has bytes its schema does not describe`);
      }
      channels[channel.topic] += 1;
      messages += 1;
    }
  } catch (err) {
    fail(`${file}: reading messages failed (${err.message})`);
  }
  console.log(JSON.stringify({ file, profile: reader.header.profile, messages, channels }));
}

main().catch((err) => fail(err.message));
