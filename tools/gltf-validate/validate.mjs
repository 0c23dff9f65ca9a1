#!/usr/bin/env node
// Runs the official Khronos glTF-Validator (npm package `gltf-validator`) on each file given
// and prints a summary of its report.
//
// Usage: node validate.mjs [--strict] [--json] [--show N] FILE...
//
//   --strict   also fail when the report has warnings (errors always fail)
//   --json     print each full report as JSON instead of the summary
//   --show N   print at most N issue messages per file (default 50; 0 = none)
//
// Exit status: 0 when every file passed, 1 when any file failed validation,
// 2 on bad arguments or a file that could not be read or parsed at all.

import { readFile } from 'node:fs/promises';
import path from 'node:path';
import process from 'node:process';
import validator from 'gltf-validator';

const SEVERITY = ['error', 'warning', 'info', 'hint'];

function usage(message) {
  if (message) console.error(`validate.mjs: ${message}`);
  console.error('usage: node validate.mjs [--strict] [--json] [--show N] FILE...');
  process.exit(2);
}

function parseArgs(argv) {
  const opts = { strict: false, json: false, show: 50, files: [] };
  for (let i = 0; i < argv.length; i++) {
    const arg = argv[i];
    if (arg === '--') {
      opts.files.push(...argv.slice(i + 1));
      break;
    } else if (arg === '--strict') {
      opts.strict = true;
    } else if (arg === '--json') {
      opts.json = true;
    } else if (arg === '--show') {
      const n = Number(argv[++i]);
      if (!Number.isInteger(n) || n < 0) usage('--show needs a non-negative integer');
      opts.show = n;
    } else if (arg === '-h' || arg === '--help') {
      usage();
    } else if (arg.startsWith('-')) {
      usage(`unknown option ${arg}`);
    } else {
      opts.files.push(arg);
    }
  }
  if (opts.files.length === 0) usage('no files given');
  return opts;
}

// Resolves external URIs (for .gltf files with separate .bin/images) relative to the file.
function externalResources(file) {
  return async (uri) => {
    const resolved = path.resolve(path.dirname(file), decodeURIComponent(uri));
    return new Uint8Array(await readFile(resolved));
  };
}

async function validateFile(file, opts) {
  let bytes;
  try {
    bytes = new Uint8Array(await readFile(file));
  } catch (err) {
    console.error(`${file}: cannot read: ${err.message}`);
    return 'fatal';
  }
  let report;
  try {
    report = await validator.validateBytes(bytes, {
      uri: path.basename(file),
      maxIssues: 0, // unlimited, so the counts are exact
      writeTimestamp: false,
      externalResourceFunction: externalResources(file),
    });
  } catch (err) {
    // A rejection means the validator could not even detect the format.
    console.error(`${file}: validator rejected the input: ${err}`);
    return 'fatal';
  }

  const issues = report.issues;
  const failed = issues.numErrors > 0 || (opts.strict && issues.numWarnings > 0);
  if (opts.json) {
    console.log(JSON.stringify({ file, report }, null, 2));
  } else {
    const verdict = failed ? 'FAIL' : 'ok';
    console.log(
      `${file}: ${verdict}: ${issues.numErrors} errors, ${issues.numWarnings} warnings, ` +
        `${issues.numInfos} infos, ${issues.numHints} hints`,
    );
    const info = report.info ?? {};
    const stats = [
      info.generator && `generator "${info.generator}"`,
      info.drawCallCount !== undefined && `${info.drawCallCount} draw calls`,
      info.totalTriangleCount !== undefined && `${info.totalTriangleCount} triangles`,
      info.totalVertexCount !== undefined && `${info.totalVertexCount} vertices`,
      info.materialCount !== undefined && `${info.materialCount} materials`,
      info.extensionsUsed?.length && `extensions ${info.extensionsUsed.join(', ')}`,
    ].filter(Boolean);
    if (stats.length) console.log(`  ${stats.join('; ')}`);
    const messages = issues.messages ?? [];
    for (const m of messages.slice(0, opts.show)) {
      const where = m.pointer ? ` at ${m.pointer}` : m.offset !== undefined ? ` at byte ${m.offset}` : '';
      console.log(`  ${SEVERITY[m.severity] ?? m.severity} ${m.code}${where}: ${m.message}`);
    }
    if (messages.length > opts.show && opts.show > 0) {
      console.log(`  ... ${messages.length - opts.show} more (use --show or --json)`);
    }
    if (issues.truncated) console.log('  (the validator truncated its issue list)');
  }
  return failed ? 'failed' : 'passed';
}

const opts = parseArgs(process.argv.slice(2));
let status = 0;
for (const file of opts.files) {
  const result = await validateFile(file, opts);
  if (result === 'fatal') status = 2;
  else if (result === 'failed' && status === 0) status = 1;
}
if (!opts.json && opts.files.length > 1) {
  console.log(`validator ${validator.version()}: ${status === 0 ? 'all files passed' : 'some files failed'}`);
}
process.exit(status);
