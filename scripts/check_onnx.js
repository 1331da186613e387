// Runs an exported roadfuse model in ONNX Runtime (npm's onnxruntime-node, CPU) on the sample
// that `roadfuse export --sample DIR` wrote, and compares its outputs with roadfuse's.
// Usage: node check_onnx.js MODEL.onnx SAMPLE_DIR [TOLERANCE]   (scripts/check_onnx.sh runs it)
// Prints one line per output with the largest absolute difference; exits 1 when an element
// differs by more than TOLERANCE * (1 + |roadfuse's value|) (default TOLERANCE 1e-5, on the
// probabilities and on the logits). float32 sums of a few thousand products taken in another
// order (roadfuse's kernels against MLAS) differ by about 1e-6 relative; an error in the graph
// (a wrong skip, padding mode or eps) by 1e-4 and more, even in a barely trained model.
'use strict';
const fs = require('fs');
const path = require('path');
const ort = require('onnxruntime-node');

const { readNpy } = require('./npy.js');

async function main() {
  const [modelPath, sampleDir, toleranceText] = process.argv.slice(2);
  if (!modelPath || !sampleDir) {
    console.error('usage: node check_onnx.js MODEL.onnx SAMPLE_DIR [TOLERANCE]');
    process.exit(2);
  }
  const tolerance = toleranceText ? Number(toleranceText) : 1e-5;
  const manifest = JSON.parse(fs.readFileSync(path.join(sampleDir, 'sample.json'), 'utf8'));
  const session = await ort.InferenceSession.create(modelPath, { executionProviders: ['cpu'] });
  const expectedInputs = manifest.inputs.map((i) => i.name);
  const files = {};
  for (const entry of manifest.inputs.concat(manifest.outputs)) files[entry.name] = entry.file;
  if (session.inputNames.join(',') !== expectedInputs.join(','))
    throw new Error('model inputs ' + session.inputNames + ' but the sample has ' + expectedInputs);
  const feeds = {};
  for (const name of expectedInputs) {
    const array = readNpy(path.join(sampleDir, files[name]));
    feeds[name] = new ort.Tensor('float32', array.data, array.shape);
  }
  const results = await session.run(feeds);
  let failed = false;
  for (const name of session.outputNames) {
    if (!(name in files)) throw new Error('the sample has no ' + name);
    const expected = readNpy(path.join(sampleDir, files[name]));
    const got = results[name];
    if (got.dims.join(',') !== expected.shape.join(','))
      throw new Error(name + ': shape ' + got.dims + ', roadfuse ' + expected.shape);
    let maxDiff = 0, maxRef = 0, ok = true;
    for (let i = 0; i < got.data.length; ++i) {
      const diff = Math.abs(got.data[i] - expected.data[i]);
      if (!(diff <= maxDiff)) maxDiff = diff;  // a NaN counts as the largest difference
      if (!(diff <= tolerance * (1 + Math.abs(expected.data[i])))) ok = false;
      maxRef = Math.max(maxRef, Math.abs(expected.data[i]));
    }
    failed = failed || !ok;
    console.log(`${ok ? 'ok' : 'FAIL'}: ${name} [${got.dims}] max |onnxruntime - roadfuse| = ` +
                `${maxDiff.toExponential(2)} (largest |value| ${maxRef.toFixed(3)}; tolerance ` +
                `${tolerance} x (1 + |value|))`);
  }
  process.exit(failed ? 1 : 0);
}

main().catch((e) => {
  console.error('check_onnx.js: ' + (e && e.message ? e.message : e));
  process.exit(1);
});
