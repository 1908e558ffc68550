// A small stand-in of the Flamenco Manager's job compiler (its Goja runtime, internal/manager/job_compilers):
// runs a job-type script under Node.js with the globals the Manager gives it and records what
// compileJob(job) authors. As the Manager: the script is strict; `author.Task(name, type)` refuses an
// empty name or type; `author.Command(name, parameters, totalStepCount)`; `job.addTask(task)` keeps a
// copy of the task as it is then (commands or dependencies added afterwards are lost, as in Go);
// `path` joins and splits with '/'; a thrown value is an error of the compile.
//
//     node flamenco_manager.js JOB_TYPE.js JOB.json     prints {"job_type": ..., "tasks": [...]} as JSON
//
// A task: {uuid, name, type, commands: [{name, parameters, totalStepCount}], dependencies: [uuids of the tasks it waits for]}.

"use strict";

const fs = require("fs");
const nodePath = require("path");
const vm = require("vm");

function main(scriptFile, jobFile) {
    const submitted = JSON.parse(fs.readFileSync(jobFile, "utf8"));
    const tasks = [];
    let nextId = 0;

    function Task(name, type) {
        name = `${name}`.trim();
        type = `${type}`.trim();
        if (!name) throw new Error("author.Task(name, type): name is required");
        if (!type) throw new Error("author.Task(name, type): type is required");
        const task = {
            uuid: `task-${nextId++}`, name, type, priority: 50, commands: [], dependencies: [],
            addCommand(command) { this.commands.push(command); },
            addDependency(dep) { this.dependencies.push(dep); },
        };
        return task;
    }

    function Command(name, parameters, totalStepCount) {
        return { name, parameters, totalStepCount: totalStepCount || 0 };
    }

    const job = {
        name: submitted.name,
        jobType: submitted.type,
        priority: submitted.priority,
        created: new Date(0),
        settings: Object.assign({}, submitted.settings || {}),
        metadata: Object.assign({}, submitted.metadata || {}),
        addTask(task) {  // Go appends a copy of the struct
            tasks.push({
                uuid: task.uuid, name: task.name, type: task.type,
                commands: JSON.parse(JSON.stringify(task.commands)),
                dependencies: task.dependencies.map((d) => d.uuid),
            });
        },
    };

    const context = vm.createContext({
        author: { Task, Command },
        path: {
            join: (...parts) => nodePath.posix.join(...parts),
            basename: (p) => nodePath.posix.basename(p),
            dirname: (p) => nodePath.posix.dirname(p),
            stem: (p) => nodePath.posix.basename(p, nodePath.posix.extname(p)),
        },
        print: () => {},
        alert: () => {},
    });
    const source = fs.readFileSync(scriptFile, "utf8");
    vm.runInContext(`"use strict";\n${source}`, context, { filename: scriptFile });
    const jobType = vm.runInContext("JOB_TYPE", context);
    context.__job = job;
    vm.runInContext("compileJob(__job)", context);
    return { job_type: JSON.parse(JSON.stringify(jobType)), tasks };
}

try {
    process.stdout.write(JSON.stringify(main(process.argv[2], process.argv[3])) + "\n");
} catch (e) {
    process.stderr.write(`compile error: ${e && e.message ? e.message : e}\n`);
    process.exit(1);
}
