// SPDX-License-Identifier: GPL-3.0-or-later
//
// MuscleRig shot: a Flamenco job type (copy this file into the Flamenco Manager's `scripts/` folder;
// its name makes the job type `musclerig-shot`). Written by MuscleRig (`musclerig farm --engine
// flamenco`, docs/pipeline.md), which also writes the job to submit for a shot (job.json).
//
// The tasks: one bake task per dynamic muscle (or per set of muscles that touch one another), all
// independent, each writing only its own bake files and never saving the .blend; then render tasks
// in frame chunks, each depending on every bake task. Quasi-static muscles, skins and bound meshes
// are computed where the frames render. Both run MuscleRig's command line inside the Worker's
// Blender (the MuscleRig extension installed there): `musclerig bake ... --no-save` and
// `musclerig render ... --bakes DIR`. Every path is relative to `shot_root`, which the Manager's
// two-way variables map for each Worker.

const JOB_TYPE = {
    label: "MuscleRig Shot",
    description: "Bakes a MuscleRig shot's dynamic muscles in parallel, then renders it in chunks",
    settings: [
        { key: "shot_root", type: "string", subtype: "dir_path", required: true, visible: "submission",
          description: "The shot root; every other path is relative to it (a two-way variable maps it per Worker)" },
        { key: "shot_blend", type: "string", required: true, visible: "submission",
          description: "The shot's .blend, relative to shot_root" },
        { key: "frame_start", type: "int32", required: true, visible: "submission",
          description: "The first frame to render" },
        { key: "frame_end", type: "int32", required: true, visible: "submission",
          description: "The last frame to render" },
        { key: "bake_start", type: "int32", required: true, visible: "submission",
          description: "The first frame the bakes cover (the scene's start: dynamic muscles are simulated from there)" },
        { key: "chunk_size", type: "int32", default: 10, propargs: { min: 1 }, visible: "submission",
          description: "Frames per render task" },
        { key: "bake_groups", type: "string", required: true, visible: "submission",
          description: "The bake tasks' muscles as JSON, one list per task: [[\"biceps\"], [\"triceps\"]] (musclerig farm writes it)" },
        { key: "bakes_dir", type: "string", required: true, default: "musclerig_cache", visible: "submission",
          description: "The bake folder, relative to shot_root" },
        { key: "renders_dir", type: "string", required: true, default: "frames", visible: "submission",
          description: "The folder the frames are written to (as <shot>_NNNN.png), relative to shot_root" },
    ],
};

// What the Worker's Blender runs: MuscleRig's command line, its arguments after `--`. A constant:
// names and paths are separate arguments, never code, and no shell reads them.
const MUSCLERIG_EXPR = "import sys; from musclerig.cli import main; sys.exit(main(sys.argv[sys.argv.index('--') + 1:]))";

function compileJob(job) {
    const settings = job.settings;
    const root = settings.shot_root;
    if (!root) {
        throw "MuscleRig shot: shot_root is empty: give the folder the shot's paths are relative to";
    }
    const blend = path.join(root, relative(settings.shot_blend, "shot_blend"));
    const bakes = path.join(root, relative(settings.bakes_dir, "bakes_dir"));
    const renders = path.join(root, relative(settings.renders_dir, "renders_dir"));
    const first = whole(settings.frame_start, "frame_start");
    const last = whole(settings.frame_end, "frame_end");
    const bakeStart = whole(settings.bake_start, "bake_start");
    const chunk = whole(settings.chunk_size, "chunk_size");
    if (last < first) {
        throw `MuscleRig shot: frames ${first}-${last}: the range is empty (the end comes before the start)`;
    }
    if (chunk < 1) {
        throw `MuscleRig shot: chunk_size ${chunk}: give 1 or more frames per render task`;
    }
    if (bakeStart > first) {
        throw `MuscleRig shot: bake_start ${bakeStart} comes after frame_start ${first}: the bakes must cover every frame rendered`;
    }
    const groups = bakeGroups(settings.bake_groups);

    const bakeTasks = [];
    for (const muscles of groups) {
        const task = author.Task(`bake ${muscles.join(", ")}`, "blender");
        const objects = muscles.map((name) => `--objects=${name}`);
        task.addCommand(musclerig(["bake", blend].concat(objects, [
            `--frames=${bakeStart}-${last}`, `--out=${bakes}`, "--no-save"])));
        bakeTasks.push(task);
        job.addTask(task);
    }
    for (let a = first; a <= last; a += chunk) {
        const b = Math.min(a + chunk - 1, last);
        const task = author.Task(`render ${a}-${b}`, "blender");
        const args = ["render", blend, `--frames=${a}-${b}`];
        if (bakeTasks.length) {
            args.push(`--bakes=${bakes}`);
        }
        args.push(`--out=${renders}`);
        task.addCommand(musclerig(args));
        for (const bakeTask of bakeTasks) {
            task.addDependency(bakeTask);
        }
        job.addTask(task);  // after its command and dependencies: the Manager keeps a copy of the task as it is now
    }
}

function musclerig(args) {
    return author.Command("blender-render", {
        exe: "{blender}",
        exeArgs: "{blenderArgs}",
        argsBefore: [],
        blendfile: "",  // MuscleRig's command opens the shot itself
        args: ["--python-exit-code", "1", "--python-expr", MUSCLERIG_EXPR, "--"].concat(args),
    });
}

function relative(value, key) {
    const text = `${value === undefined || value === null ? "" : value}`.replace(/\\/g, "/");
    const parts = text.split("/").filter((p) => p !== "" && p !== ".");
    if (!parts.length || text.startsWith("/") || /^[A-Za-z]:/.test(text) || parts.indexOf("..") >= 0) {
        throw `MuscleRig shot: ${key} '${text}': give a path relative to shot_root, inside it`;
    }
    if (/\{[^{}]*\}/.test(text)) {
        throw `MuscleRig shot: ${key} '${text}' holds '{...}', which the Manager replaces with its variables; rename it`;
    }
    return parts.join("/");
}

function whole(value, key) {
    const n = Number(value);
    if (!Number.isInteger(n)) {
        throw `MuscleRig shot: ${key} '${value}' is not a whole number`;
    }
    return n;
}

function bakeGroups(text) {
    let groups;
    try {
        groups = JSON.parse(text || "[]");
    } catch (e) {
        throw `MuscleRig shot: bake_groups is not JSON (${e}); musclerig farm writes it`;
    }
    const ok = Array.isArray(groups) && groups.every((g) => Array.isArray(g) && g.length > 0
        && g.every((n) => typeof n === "string" && n.length > 0));
    if (!ok) {
        throw "MuscleRig shot: bake_groups must be a list of lists of muscle names, e.g. [[\"biceps\"], [\"triceps\"]]";
    }
    for (const g of groups) {
        for (const name of g) {
            if (/\{[^{}]*\}/.test(name)) {
                throw `MuscleRig shot: muscle '${name}' holds '{...}', which the Manager replaces with its variables; rename it`;
            }
        }
    }
    return groups;
}
