// Reading float32 .npy files for the Node.js checks (scripts/check_onnx.js, bench/ort_infer.js).
'use strict';
const fs = require('fs');

// A little-endian float32 .npy file (version 1.0, C order) as {shape, data}.
function readNpy(file) {
  const bytes = fs.readFileSync(file);
  if (bytes.toString('latin1', 1, 6) !== 'NUMPY') throw new Error(file + ': not a .npy file');
  const headerLength = bytes.readUInt16LE(8);
  const header = bytes.toString('latin1', 10, 10 + headerLength);
  if (!header.includes("'descr': '<f4'") || !header.includes("'fortran_order': False"))
    throw new Error(file + ': expected a C-order <f4 array, got ' + header.trim());
  const shape = header.match(/'shape': \(([^)]*)\)/)[1].split(',').map((s) => s.trim())
    .filter((s) => s.length).map(Number);
  const start = 10 + headerLength;
  const data = new Float32Array(bytes.buffer.slice(bytes.byteOffset + start, bytes.byteOffset + bytes.length));
  const count = shape.reduce((a, b) => a * b, 1);
  if (data.length !== count) throw new Error(file + ': ' + data.length + ' values for shape ' + shape);
  return { shape, data };
}

module.exports = { readNpy };
