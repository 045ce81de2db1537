#!/usr/bin/env bash
# Foxglove's published JSON schemas (the npm package @foxglove/schemas) into DIR, one file per
# message (SceneUpdate.json, ...), for benches/foxglove_validate.py. Needs node and npm.
#   bash benches/foxglove_schemas.sh DIR [VERSION]
set -euo pipefail
dir=$(realpath -m "${1:?usage: foxglove_schemas.sh DIR [VERSION]}")
version=${2:-2.1.0}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$dir"
(cd "$tmp" && npm install --silent --no-audit --no-fund "@foxglove/schemas@$version" > /dev/null)
(cd "$tmp" && node -e '
const s = require("@foxglove/schemas/jsonschema");
const fs = require("fs");
for (const [k, v] of Object.entries(s)) fs.writeFileSync(process.argv[1] + "/" + k + ".json", JSON.stringify(v));
console.log(Object.keys(s).length + " schemas of @foxglove/schemas " + require("@foxglove/schemas/package.json").version + " in " + process.argv[1]);
' "$dir")
