// Runs a Flamenco job type's compileJob() under Node with a mock of the Manager's API, and
// prints the tasks as JSON with each command's full Worker command line. For offline checks
// of farm/flamenco/*.js (there is no Flamenco Manager here):
//
//   node farm/flamenco/compile_job.js farm/flamenco/rsm_render.js JOB.json
//
// JOB.json: {"settings": {...}, "created": "2026-01-01T00:00:00Z",
//            "variables": {"blender": "/usr/bin/blender", "blenderArgs": "-b -y"}}
// Exits with 3 and "COMPILE ERROR: <what compileJob threw>" on stderr when it refuses the job.
// Output: {"tasks": [{"name", "type", "dependencies": [names], "commands": [{"name",
//          "parameters", "argv": [exe, args...]}]}]}. argv is put together the way the
// Worker's blender-render command does: exe, exeArgs split like a shell, argsBefore, blendfile,
// args, with {variables} replaced (the Manager's variable expansion).
//
// The mock follows Flamenco 3.x: author.Task/author.Command, job.addTask, task.addCommand,
// task.addDependency, frameChunker (frame list "1-5, 8" split into chunks of chunk_size frames,
// each written as compact ranges "1-3", "4-5,8"), path (POSIX), formatTimestampLocal, print.

"use strict";
const fs = require("fs");
const nodePath = require("path");
const vm = require("vm");

function parseFrames(text) {
    const frames = [];
    for (const part of String(text).split(",")) {
        const item = part.trim();
        if (!item) continue;
        const m = /^(-?\d+)(?:-(-?\d+))?$/.exec(item);
        if (!m) throw new Error(`bad frame range ${JSON.stringify(item)}`);
        const a = parseInt(m[1], 10), b = m[2] === undefined ? a : parseInt(m[2], 10);
        for (let f = a; f <= b; f++) frames.push(f);
    }
    return frames;
}

function compactRanges(frames) {
    const parts = [];
    let start = frames[0], prev = frames[0];
    for (const f of frames.slice(1).concat([null])) {
        if (f !== null && f === prev + 1) { prev = f; continue; }
        parts.push(start === prev ? `${start}` : `${start}-${prev}`);
        start = prev = f;
    }
    return parts.join(",");
}

function frameChunker(frames, chunkSize) {
    const all = parseFrames(frames);
    const size = Math.max(1, chunkSize | 0);
    const chunks = [];
    for (let i = 0; i < all.length; i += size) chunks.push(compactRanges(all.slice(i, i + size)));
    return chunks;
}

// Split like a POSIX shell (what the Worker does with exeArgs): quotes and backslashes.
function shellSplit(text) {
    const out = [];
    let cur = null, quote = null;
    for (let i = 0; i < text.length; i++) {
        const c = text[i];
        if (quote) {
            if (c === quote) quote = null;
            else if (c === "\\" && quote === '"' && i + 1 < text.length) cur += text[++i];
            else cur += c;
        } else if (c === "'" || c === '"') { quote = c; cur = cur || ""; }
        else if (c === "\\" && i + 1 < text.length) { cur = (cur || "") + text[++i]; }
        else if (/\s/.test(c)) { if (cur !== null) { out.push(cur); cur = null; } }
        else cur = (cur || "") + c;
    }
    if (quote) throw new Error(`unbalanced quote in ${JSON.stringify(text)}`);
    if (cur !== null) out.push(cur);
    return out;
}

function expand(value, variables) {
    if (typeof value === "string") {
        return value.replace(/{([^}]+)}/g, (m, name) => (name in variables ? variables[name] : m));
    }
    if (Array.isArray(value)) return value.map((v) => expand(v, variables));
    if (value && typeof value === "object") {
        const out = {};
        for (const key of Object.keys(value)) out[key] = expand(value[key], variables);
        return out;
    }
    return value;
}

function workerArgv(command, variables) {
    const p = expand(command.parameters, variables);
    if (command.name !== "blender-render") return null;
    return [p.exe].concat(shellSplit(p.exeArgs || ""), p.argsBefore || [], [p.blendfile],
                          p.args || []);
}

function main() {
    const [script, jobFile] = process.argv.slice(2);
    const job = JSON.parse(fs.readFileSync(jobFile, "utf8"));
    const variables = job.variables || {};
    const tasks = [];
    const author = {
        Task(name, type) {
            const task = { name, type, commands: [], dependencies: [],
                           addCommand(c) { this.commands.push(c); },
                           addDependency(t) { this.dependencies.push(t.name); } };
            return task;
        },
        Command(name, parameters) { return { name, parameters }; },
    };
    const jobObject = { settings: job.settings, created: job.created || "2026-01-01T00:00:00Z",
                        addTask(t) { tasks.push(t); } };
    const context = vm.createContext({
        author, frameChunker, print: (...a) => process.stderr.write(a.join(" ") + "\n"),
        path: { join: nodePath.posix.join, dirname: nodePath.posix.dirname,
                basename: nodePath.posix.basename,
                stem: (p) => nodePath.posix.basename(p, nodePath.posix.extname(p)) },
        formatTimestampLocal: (t) => String(t).replace(/[-:]/g, "").replace("T", "-").slice(0, 15),
    });
    vm.runInContext(fs.readFileSync(script, "utf8") + "\nthis.JOB_TYPE = JOB_TYPE;", context,
                    { filename: script });
    try {
        context.compileJob(jobObject);
    } catch (error) {  // job types throw strings; the Manager refuses the job with it
        process.stderr.write(`COMPILE ERROR: ${error}\n`);
        process.exit(3);
    }
    const out = tasks.map((t) => ({
        name: t.name, type: t.type, dependencies: t.dependencies,
        commands: t.commands.map((c) => ({ name: c.name, parameters: c.parameters,
                                           argv: workerArgv(c, variables) })),
    }));
    process.stdout.write(JSON.stringify({ job_type: context.JOB_TYPE, tasks: out,
                                          settings: jobObject.settings }, null, 1) + "\n");
}

main();
