// Foxglove Studio's own code, run on what replaykit writes for Foxglove.
//
//   node tools/foxglove/check.js < request.json > answer.json
//
// The request is {"channels": [{topic, schemaName, schemaEncoding, schema, messages}],
// "paths": ["/topic.field", ...]}; the answer has, per channel, the datatypes Studio's
// `parseJsonSchema` derives from the schema (or its error) and each message as Studio
// deserializes it, per path what Studio's message path parser makes of it, the panel types
// Studio ships, and the `foxglove.Log` schema of `@foxglove/schemas`. `tests/golden/test_foxglove.py` drives it.
//
// Both functions are loaded from the published `@foxglove/studio-base` package installed
// beside this file (`npm ci` here; versions in package.json), not copied: the package is a
// webpack bundle that exports neither, so this finds each in the bundle by its source
// module's name and evaluates that code, as the bundle would.
"use strict";
const fs = require("fs");
const path = require("path");
const vm = require("vm");

const studio = path.dirname(require.resolve("@foxglove/studio-base/package.json"));
const assets = path.join(studio, "assets");

// `parseJsonSchema` (mcap-support/src/parseJsonSchema.ts) is a module webpack concatenated
// into the MCAP worker's chunk: its text runs from its module marker to the next module.
function loadParseJsonSchema() {
  const marker = "// CONCATENATED MODULE: ../mcap-support/src/parseJsonSchema.ts";
  const files = fs.readdirSync(assets).filter((f) => f.endsWith(".js"));
  files.sort((a, b) => fs.statSync(path.join(assets, a)).size - fs.statSync(path.join(assets, b)).size);
  for (const f of files) {
    const text = fs.readFileSync(path.join(assets, f), "utf8");
    const start = text.indexOf(marker);
    if (start < 0) continue;
    const rest = text.slice(start + marker.length);
    const end = rest.search(/\n(\/\/ EXTERNAL MODULE|;\/\/ CONCATENATED MODULE)/);
    const code = rest.slice(0, end);
    // Its one outside name is @protobufjs/base64, used only for base64-encoded strings.
    const context = { base64: undefined };
    vm.runInNewContext(`${code}\nthis.parseJsonSchema = parseJsonSchema;`, context, { filename: f });
    return context.parseJsonSchema;
  }
  throw new Error(`no ${marker} in ${assets}`);
}

// `parseRosPath` (src/components/MessagePathSyntax/parseRosPath.ts, the Plot and State
// Transitions panels' message path parser) is a module of the main bundle: load it and the
// modules it requires with a minimal webpack runtime.
function loadParseRosPath() {
  const text = fs.readFileSync(path.join(assets, "index.js"), "utf8");
  const header = /\n\/\*\*\*\/ (\d+):\n\/\*\*\*\/ \(/g;
  const starts = [];
  for (let m; (m = header.exec(text)); ) starts.push([m[1], m.index, header.lastIndex - 1]);
  const source = new Map();
  for (let i = 0; i < starts.length; i++) {
    const [id, , body] = starts[i];
    const stop = i + 1 < starts.length ? starts[i + 1][1] : text.length;
    if (!source.has(id)) source.set(id, text.slice(body, stop).replace(/\),?\s*$/, ")"));
  }
  const cache = new Map();
  function require_(id) {
    id = String(id);
    if (cache.has(id)) return cache.get(id).exports;
    const module = { id, loaded: false, exports: {}, children: [], paths: [] };
    cache.set(id, module);
    const factory = vm.runInThisContext(source.get(id), { filename: `studio-base module ${id}` });
    factory.call(module.exports, module, module.exports, require_);
    return module.exports;
  }
  require_.d = (exports, defs) => {
    for (const key of Object.keys(defs)) {
      if (!Object.prototype.hasOwnProperty.call(exports, key)) {
        Object.defineProperty(exports, key, { enumerable: true, get: defs[key] });
      }
    }
  };
  require_.n = (module) => {
    const getter = module && module.__esModule ? () => module.default : () => module;
    require_.d(getter, { a: getter });
    return getter;
  };
  require_.r = (exports) => Object.defineProperty(exports, "__esModule", { value: true });
  require_.o = (obj, key) => Object.prototype.hasOwnProperty.call(obj, key);
  require_.g = globalThis;
  require_.nmd = (module) => module;
  const id = [...source.keys()].find((k) => source.get(k).includes("const parseRosPath = "));
  if (id === undefined) throw new Error("no parseRosPath module in the studio-base bundle");
  const exports = require_(id);
  const parse = Object.values(Object.getOwnPropertyDescriptors(exports))
    .map((d) => d.get())
    .find((f) => typeof f === "function" && f.name === "memoized");
  if (parse === undefined) throw new Error("the parseRosPath module exports no parser");
  return parse;
}

// The panel types Studio ships (its `getBuiltin` panel list, src/panels/index.ts).
function builtinPanels() {
  const text = fs.readFileSync(path.join(assets, "index.js"), "utf8");
  const start = text.indexOf("const getBuiltin = (t) => [");
  if (start < 0) throw new Error("no builtin panel list in the studio-base bundle");
  const list = text.slice(start, text.indexOf("\n];", start));
  return [...list.matchAll(/^ {8}type: "([^"]+)",$/gm)].map((m) => m[1]);
}

function main() {
  const request = JSON.parse(fs.readFileSync(0, "utf8"));
  const parseJsonSchema = loadParseJsonSchema();
  const parseRosPath = loadParseRosPath();
  const channels = request.channels.map((ch) => {
    try {
      // What Studio's parseChannel does for a json channel with a jsonschema schema.
      if (ch.schemaEncoding !== "jsonschema") throw new Error(`schema encoding ${ch.schemaEncoding}`);
      const schema = JSON.parse(ch.schema);
      if (typeof schema !== "object") throw new Error(`Invalid schema, got ${typeof schema}`);
      const { datatypes, postprocessValue } = parseJsonSchema(schema, ch.schemaName);
      const messages = ch.messages.map((m) => postprocessValue(JSON.parse(m)));
      return { topic: ch.topic, datatypes: Object.fromEntries(datatypes), messages };
    } catch (e) {
      return { topic: ch.topic, error: String(e && e.message ? e.message : e) };
    }
  });
  const paths = Object.fromEntries(request.paths.map((p) => [p, parseRosPath(p) ?? null]));
  const log = require("@foxglove/schemas/jsonschema").Log;
  const panels = builtinPanels();
  process.stdout.write(JSON.stringify({ channels, paths, panels, foxgloveLog: log }));
}

main();
