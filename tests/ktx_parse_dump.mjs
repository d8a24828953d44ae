// Read a KTX2 file with the ktx-parse npm package (the parser three.js and glTF-Transform
// use) and print what it found as JSON: header, DFD, key/values, level bytes (base64).
// usage: node ktx_parse_dump.mjs PATH_TO_KTX_PARSE_MODULE FILE.ktx2
import { readFileSync } from "node:fs";
import { pathToFileURL } from "node:url";

const [modPath, file] = process.argv.slice(2);
const { read } = await import(pathToFileURL(modPath).href);
const c = read(new Uint8Array(readFileSync(file)));
const kv = {};
for (const [k, v] of Object.entries(c.keyValue)) {
  kv[k] = typeof v === "string" ? v : new TextDecoder().decode(v);
}
const d = c.dataFormatDescriptor[0];
console.log(JSON.stringify({
  vkFormat: c.vkFormat,
  typeSize: c.typeSize,
  pixelWidth: c.pixelWidth,
  pixelHeight: c.pixelHeight,
  pixelDepth: c.pixelDepth,
  layerCount: c.layerCount,
  faceCount: c.faceCount,
  levelCount: c.levels.length,
  supercompressionScheme: c.supercompressionScheme,
  dfd: {
    vendorId: d.vendorId, descriptorType: d.descriptorType, versionNumber: d.versionNumber,
    colorModel: d.colorModel, colorPrimaries: d.colorPrimaries,
    transferFunction: d.transferFunction, flags: d.flags, bytesPlane: Array.from(d.bytesPlane),
    samples: d.samples.map((s) => ({
      bitOffset: s.bitOffset, bitLength: s.bitLength, channelType: s.channelType,
      sampleLower: s.sampleLower, sampleUpper: s.sampleUpper,
    })),
  },
  keyValue: kv,
  levels: c.levels.map((l) => ({
    uncompressedByteLength: Number(l.uncompressedByteLength),
    data: Buffer.from(l.levelData).toString("base64"),
  })),
}));
