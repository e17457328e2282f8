#!/usr/bin/env node
// Validates one .glb/.gltf with the Khronos glTF validator; prints the report as JSON.
// Exit code: 0 = no errors, 1 = errors, 2 = usage / read failure.
'use strict';
const fs = require('fs');
const validator = require('gltf-validator');

const file = process.argv[2];
if (!file) {
  console.error('usage: validate.js FILE.glb');
  process.exit(2);
}
let data;
try {
  data = new Uint8Array(fs.readFileSync(file));
} catch (e) {
  console.error(`${file}: ${e.message}`);
  process.exit(2);
}
validator.validateBytes(data, { uri: file, maxIssues: 100 })
  .then((report) => {
    console.log(JSON.stringify(report, null, 1));
    process.exit(report.issues.numErrors > 0 ? 1 : 0);
  })
  .catch((e) => {
    console.error(`${file}: validator failed: ${e}`);
    process.exit(2);
  });
