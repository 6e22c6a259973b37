// SPDX-License-Identifier: GPL-3.0-or-later
//
// Flamenco 3.x custom job type: render a frame range with the RSM Render engine, in chunks.
//
// Install: copy this file into the `scripts/` folder next to the Flamenco Manager executable
// and restart the Manager; the job type "RSM Render" then shows in the Flamenco add-on in
// Blender. Put the add-on zip (`python tools/build_zip.py`, in dist/) on the shared storage
// and give its path, as the Workers see it, in the job's "RSM add-on zip" setting (Flamenco
// two-way variables such as {jobs} work in it).
//
// What every render task runs (Flamenco's blender-render command puts {blenderArgs}, then
// argsBefore, the blend file, then args):
//
//   {blender} {blenderArgs} --factory-startup --python-exit-code 2 --python-expr SETUP \
//       FILE.blend -E RSM --render-output OUT/###### --render-format FMT -s S -e E -a
//
// SETUP unpacks the zip once per Worker machine into a folder named after the zip's SHA-256
// (a new zip is a new folder, so Workers never mix versions, and tasks running at the same
// time on one machine do not race), puts it first on sys.path and registers the add-on
// before the blend file loads. --factory-startup keeps an add-on installed in the Worker's
// own preferences out of the way; --python-exit-code makes Blender exit with status 2 when
// the add-on cannot register (e.g. a core built for another Python), so the task fails
// instead of Blender rendering the frames with another engine, which it does when the
// file's engine is not available.
//
// The compiler API used (JOB_TYPE, compileJob, author.Task, author.Command("blender-render"),
// frameChunker, path, formatTimestampLocal) is the one of Flamenco 3.x, as in its built-in
// simple_blender_render.js.

const JOB_TYPE = {
    label: "RSM Render",
    description: "Render frames with the RSM Render engine, shipping its add-on zip to the Workers",
    settings: [
        // Settings for artists to determine:
        { key: "frames", type: "string", required: true,
          eval: "f'{C.scene.frame_start}-{C.scene.frame_end}'",
          description: "Frame range to render. Examples: '47', '1-30', '3, 5-10, 47-327'" },
        { key: "chunk_size", type: "int32", default: 10, propargs: { min: 1 },
          description: "Number of frames to render in one Blender process (one task)",
          visible: "submission" },
        { key: "addon_zip", type: "string", subtype: "file_path", required: true,
          default: "{jobs}/rsm_render.zip", visible: "submission",
          description: "The RSM Render add-on zip (tools/build_zip.py) on the shared storage, " +
                       "as the Workers see it" },

        // render_output_root + add_path_components determine render_output_path.
        { key: "render_output_root", type: "string", subtype: "dir_path", required: true,
          visible: "submission",
          description: "Base directory of where render output is stored" },
        { key: "add_path_components", type: "int32", required: true, default: 0,
          propargs: { min: 0, max: 32 }, visible: "submission",
          description: "Number of path components of the blend file to use in the render output path" },
        { key: "render_output_path", type: "string", subtype: "file_path", editable: false,
          eval: "str(Path(abspath(settings.render_output_root), last_n_dir_parts(settings.add_path_components), jobname, '{timestamp}', '######'))",
          description: "Final file path of where render output will be saved" },

        // Automatically evaluated settings:
        { key: "blendfile", type: "string", required: true,
          description: "Path of the Blend file to render", visible: "web" },
        { key: "format", type: "string", required: true,
          eval: "C.scene.render.image_settings.file_format", visible: "web" },
        { key: "engine", type: "string", required: true, eval: "C.scene.render.engine",
          visible: "hidden" },
    ]
};

// Video file formats: this job type writes image sequences only.
const videoFormats = ["FFMPEG", "AVI_RAW", "AVI_JPEG"];

// Run by Blender (--python-expr) before the blend file loads; ZIP_PATH is replaced by the
// zip's path as a Python string literal.
const SETUP_PYTHON = [
    "def _rsm_setup(zip_path):",
    "    import hashlib, os, shutil, sys, tempfile, zipfile",
    "    with open(zip_path, 'rb') as f:",
    "        digest = hashlib.sha256(f.read()).hexdigest()[:16]",
    "    root = os.path.join(tempfile.gettempdir(), 'rsm_render-' + digest)",
    "    if not os.path.isdir(os.path.join(root, 'rsm_render')):",
    "        tmp = '%s.%d.tmp' % (root, os.getpid())",
    "        with zipfile.ZipFile(zip_path) as z:",
    "            z.extractall(tmp)",
    "        try:",
    "            os.rename(tmp, root)",
    "        except OSError:  # another task on this machine unpacked it first",
    "            shutil.rmtree(tmp, ignore_errors=True)",
    "    sys.path.insert(0, root)",
    "    import rsm_render",
    "    rsm_render.register()",
    "    print('RSM Render add-on from ' + os.path.dirname(rsm_render.__file__))",
    "_rsm_setup(ZIP_PATH)",
].join("\n");

function compileJob(job) {
    print("RSM Render job submitted");
    const settings = job.settings;
    if (videoFormats.indexOf(settings.format) >= 0) {
        throw `This job type only renders images, and not "${settings.format}"`;
    }
    if (settings.engine && settings.engine != "RSM") {
        throw `The blend file renders with "${settings.engine}": choose RSM as its render engine`;
    }
    if (!settings.addon_zip) {
        throw "no addon_zip setting: the path of the RSM Render add-on zip on the shared storage";
    }

    const renderOutput = renderOutputPath(job);
    // Show the render output actually used when the job is looked at later.
    settings.render_output_path = renderOutput;

    for (const task of authorRenderTasks(settings, renderOutput)) {
        job.addTask(task);
    }
}

// Field replacement on the render output path.
function renderOutputPath(job) {
    const path = job.settings.render_output_path;
    if (!path) {
        throw "no render_output_path setting!";
    }
    return path.replace(/{([^}]+)}/g, (match, group0) => {
        switch (group0) {
        case "timestamp":
            return formatTimestampLocal(job.created);
        default:
            return match;
        }
    });
}

// A Python string literal of a path (JSON string syntax is valid Python for any path).
function pythonString(text) {
    return JSON.stringify(String(text));
}

// The Blender arguments that select the frames of one chunk ("1-10", "7" or "1,3,5-6").
function frameArgs(chunk) {
    const range = /^\s*(-?\d+)\s*(?:-\s*(-?\d+)\s*)?$/.exec(chunk);
    if (range) {
        const start = range[1], end = range[2] === undefined ? range[1] : range[2];
        return ["-s", start, "-e", end, "-a"];
    }
    // Not one contiguous range: Blender's -f takes a comma list with ".." ranges.
    return ["-f", chunk.replace(/\s+/g, "").replace(/(\d)-/g, "$1..")];
}

function setupArgs(zipPath) {
    return ["--factory-startup", "--python-exit-code", "2",
            "--python-expr", SETUP_PYTHON.replace("ZIP_PATH", pythonString(zipPath))];
}

function authorRenderTasks(settings, renderOutput) {
    const renderDir = path.dirname(renderOutput);
    const tasks = [];
    for (const chunk of frameChunker(settings.frames, settings.chunk_size)) {
        const task = author.Task(`render-${chunk}`, "blender");
        const command = author.Command("blender-render", {
            exe: "{blender}",
            exeArgs: "{blenderArgs}",
            argsBefore: setupArgs(settings.addon_zip),
            blendfile: settings.blendfile,
            args: [
                "-E", "RSM",
                "--render-output", path.join(renderDir, path.basename(renderOutput)),
                "--render-format", settings.format,
            ].concat(frameArgs(chunk)),
        });
        task.addCommand(command);
        tasks.push(task);
    }
    return tasks;
}
