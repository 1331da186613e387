// Times a bench network in ONNX Runtime (npm's onnxruntime-node, CPU execution provider) and
// prints one JSON line like bench_nn's model rows (bench/compare.sh runs it).
//
//   node bench/ort_infer.js DIR/<name>.json [--threads T] [--batch B] [--reps R]
//
// The manifest is what `bench_nn --export-onnx DIR --models <name>` writes: the ONNX file, the
// benchmark's input per ONNX input (.npy, the first B images are fed), the forward's conv FLOPs
// per image and our first logit. The session: T intra-op threads (default 2), 1 inter-op thread,
// sequential execution, every graph optimisation. One warm-up run, then R timed runs (default 3);
// `seconds` is their median, as bench_nn's. Only "logits" is fetched, the output bench_nn's
// inference pass computes. Exits 1 when ONNX Runtime's first logit differs from ours by more than
// 1e-4 x (1 + |ours|): then the two sides would not be running the same network.
'use strict';
const fs = require('fs');
const path = require('path');
const ort = require('onnxruntime-node');

const { readNpy } = require(path.join(__dirname, '..', 'scripts', 'npy.js'));

function parseArgs(argv) {
  const args = { manifest: null, threads: 2, batch: 4, reps: 3 };
  for (let i = 0; i < argv.length; ++i) {
    const flag = argv[i];
    const number = () => {
      const text = argv[++i];
      const value = Number(text);
      if (!Number.isInteger(value) || value < 1) throw new Error(flag + ': expected a positive integer, got ' + text);
      return value;
    };
    if (flag === '--threads') args.threads = number();
    else if (flag === '--batch') args.batch = number();
    else if (flag === '--reps') args.reps = number();
    else if (!flag.startsWith('--') && args.manifest === null) args.manifest = flag;
    else throw new Error('unknown argument ' + flag);
  }
  if (args.manifest === null)
    throw new Error('usage: node ort_infer.js DIR/<name>.json [--threads T] [--batch B] [--reps R]');
  return args;
}

function median(values) {
  const v = values.slice().sort((a, b) => a - b);
  const n = v.length;
  return n % 2 ? v[(n - 1) / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

async function main() {
  const args = parseArgs(process.argv.slice(2));
  const dir = path.dirname(args.manifest);
  const manifest = JSON.parse(fs.readFileSync(args.manifest, 'utf8'));
  for (const field of ['name', 'onnx', 'inputs', 'gflop_per_image', 'value'])
    if (!(field in manifest)) throw new Error(args.manifest + ': no field "' + field + '"');
  const session = await ort.InferenceSession.create(path.join(dir, manifest.onnx), {
    executionProviders: ['cpu'],
    intraOpNumThreads: args.threads,
    interOpNumThreads: 1,
    executionMode: 'sequential',
    graphOptimizationLevel: 'all',
  });
  const feeds = {};
  for (const input of manifest.inputs) {
    const array = readNpy(path.join(dir, input.file));
    if (args.batch > array.shape[0])
      throw new Error(input.file + ': holds ' + array.shape[0] + ' images, --batch ' + args.batch);
    const shape = [args.batch].concat(array.shape.slice(1));
    const count = shape.reduce((a, b) => a * b, 1);
    feeds[input.name] = new ort.Tensor('float32', array.data.subarray(0, count), shape);
  }
  if (!session.outputNames.includes('logits'))
    throw new Error(manifest.onnx + ': no "logits" output (outputs ' + session.outputNames + ')');
  let value = 0;
  const infer = async () => {
    const results = await session.run(feeds, ['logits']);
    value = results.logits.data[0];
  };
  await infer();  // warm-up
  const times = [];
  for (let r = 0; r < args.reps; ++r) {
    const t0 = process.hrtime.bigint();
    await infer();
    times.push(Number(process.hrtime.bigint() - t0) * 1e-9);
  }
  const seconds = median(times);
  const gflop = manifest.gflop_per_image * args.batch;
  const version = require('onnxruntime-node/package.json').version;
  const diff = Math.abs(value - manifest.value);
  console.log(JSON.stringify({
    side: 'ort', kind: 'model', name: manifest.name, pass: 'infer', seconds: Number(seconds.toFixed(6)),
    images_per_s: Number((args.batch / seconds).toFixed(3)), gflop: Number(gflop.toFixed(4)),
    gflops: Number((gflop / seconds).toFixed(2)), batch: args.batch, threads: args.threads,
    precision: 'fp32', runtime: 'onnxruntime-node ' + version, value: Number(value.toFixed(6)),
    value_ours: manifest.value, value_diff: Number(diff.toExponential(2)),
  }));
  if (!(diff <= 1e-4 * (1 + Math.abs(manifest.value)))) {
    console.error(`ort_infer.js: ${manifest.name}: ONNX Runtime's first logit ${value} differs from ours ` +
                  `${manifest.value}: not the same network`);
    process.exit(1);
  }
}

main().catch((e) => {
  console.error('ort_infer.js: ' + (e && e.message ? e.message : e));
  process.exit(1);
});
