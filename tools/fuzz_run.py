"""Runs every fuzz target (docs/fuzzing.md): the native libFuzzer binaries in build/fuzz and the
atheris targets of tools/fuzz_python.py, and writes a table of the results.

    tools/fuzz_run.py smoke              each target once over its seeds (native/fuzz/seeds/<target>)
    tools/fuzz_run.py fuzz --seconds 600 all targets for about that long in total, split evenly
    tools/fuzz_run.py fuzz --only mms,osim --seconds 60

`make fuzz-smoke` and `make fuzz` call it. Smoke fails (exit 1) if any seed crashes. Fuzzing goes on
past a crash (native: libFuzzer's fork mode with -ignore_crashes; Python: the target restarted with
that crash's signature set aside) and exits 1 if it found any; crash files are kept in
build/fuzz/crashes/<target>/, the corpora grown in build/fuzz/corpus/<target>/, the logs in
build/fuzz/logs/, the table in build/fuzz/results.md (and .json).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
SEEDS = os.path.join(ROOT, "native", "fuzz", "seeds")

# target -> what it reads (the table in docs/fuzzing.md)
NATIVE = {
    "mesh_off": "OFF meshes (io::read_mesh) + closedness check",
    "mesh_obj": "OBJ meshes (io::read_mesh) + closedness check",
    "mesh_ply": "PLY meshes, ASCII and binary (io::read_mesh) + closedness check",
    "mesh_stl": "STL meshes, ASCII and binary (io::read_mesh) + closedness check",
    "iv": "Open Inventor .iv meshes (MuscleRig's reader) + closedness check",
    "tpl": ".tpl templates: block format, template, skeleton, forward kinematics",
    "jts": ".jts joint limits: limits, newton skeleton built and posed with them",
    "mms": ".mms parameters: reader, validation, write and read back",
    "model": ".M model files: reader, write and read back",
    "muscle": "mesh geometry -> resample -> muscle -> steps (finite positions)",
    "osim": "native OpenSim model from a description struct: validate, frames, paths, wraps, moment arms",
    "skin": "skin layout from landmarks + frame step (primitives, sources, two poses)",
}
PYTHON = {
    "osim_xml": ".osim XML reader (musclerig.osim) + build_osim_model + lengths, moment arms",
    "vtp": ".vtp PolyData reader (musclerig.vtp), every encoding",
    "motion": ".mot/.sto motions (musclerig.osim.read_motion), with and without a model",
    "bake_npz": ".npz bakes: musclerig.bake_files.read (np.load, validate_bake_arrays) + MuscleSystem.set_bake",
    "bindings": "the bindings' array and index checks (meshes, resample, RigPose, set_bake, OsimModel)",
}
TARGETS = {**NATIVE, **PYTHON}

STAT = re.compile(r"#(\d+):?\s+(?:\w+\s+)?cov: (\d+) ft: (\d+)")
DONE_RUNS = re.compile(r"Done (\d+) runs in")
FORK_CRASHES = re.compile(r"oom/timeout/crash: (\d+)/(\d+)/(\d+)")
SIGNATURE = re.compile(r"^fuzz: signature (\S+)", re.M)


def command(target: str, build: str, flags: list[str], dirs: list[str]) -> list[str]:
    if target in NATIVE:
        return [os.path.join(build, f"fuzz_{target}")] + flags + dirs
    return [sys.executable, os.path.join(ROOT, "tools", "fuzz_python.py"), target] + flags + dirs


def run(cmd, log_path, env=None, timeout=None) -> tuple[int, str]:
    with open(log_path, "ab") as log:
        log.write(("$ " + " ".join(cmd) + "\n").encode())
        log.flush()
        try:
            rc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, timeout=timeout,
                                cwd=os.path.dirname(log_path)).returncode
        except subprocess.TimeoutExpired:
            rc = -9
    with open(log_path, "rb") as f:
        return rc, f.read().decode("utf-8", "replace")


def figures(text: str) -> dict:
    execs = cov = ft = 0
    for m in STAT.finditer(text):
        execs, cov, ft = int(m.group(1)), int(m.group(2)), int(m.group(3))
    done = DONE_RUNS.findall(text)
    if done:
        execs = max(execs, int(done[-1]))
    return {"execs": execs, "cov": cov, "ft": ft}


def artifacts(d: str) -> list[str]:
    return sorted(f for f in os.listdir(d) if f.startswith(("crash-", "timeout-", "oom-", "leak-"))) if os.path.isdir(d) else []


def smoke(target: str, build: str, out: str) -> dict:
    crashes = os.path.join(out, "crashes", target)
    os.makedirs(crashes, exist_ok=True)
    scratch = os.path.join(out, "smoke", target)  # libFuzzer's first corpus dir is writable: not the seeds
    shutil.rmtree(scratch, ignore_errors=True)
    os.makedirs(scratch)
    log = os.path.join(out, "logs", f"smoke-{target}.log")
    if os.path.exists(log):
        os.unlink(log)
    seeds = os.path.join(SEEDS, target)
    t0 = time.time()
    rc, text = run(command(target, build, ["-runs=0", "-timeout=60", "-rss_limit_mb=4096",
                                           f"-artifact_prefix={crashes}/"], [scratch, seeds]), log, timeout=600)
    r = figures(text)
    r.update(target=target, seconds=round(time.time() - t0, 1), seeds=len(os.listdir(seeds)), rc=rc,
             crashes=0 if rc == 0 else 1, log=os.path.relpath(log, ROOT))
    return r


def fuzz(target: str, build: str, out: str, seconds: int) -> dict:
    crashes = os.path.join(out, "crashes", target)
    corpus = os.path.join(out, "corpus", target)
    os.makedirs(crashes, exist_ok=True)
    os.makedirs(corpus, exist_ok=True)
    log = os.path.join(out, "logs", f"fuzz-{target}.log")
    if os.path.exists(log):
        os.unlink(log)
    seeds = os.path.join(SEEDS, target)
    before = set(artifacts(crashes))
    common = ["-timeout=10", "-rss_limit_mb=4096", "-max_len=65536", "-print_funcs=0", f"-artifact_prefix={crashes}/"]
    t0 = time.time()
    r = {"target": target, "execs": 0, "cov": 0, "ft": 0, "signatures": []}
    if target in NATIVE:
        flags = common + [f"-max_total_time={seconds}", "-fork=1", "-ignore_crashes=1", "-ignore_timeouts=1",
                          "-ignore_ooms=1"]
        rc, text = run(command(target, build, flags, [corpus, seeds]), log, timeout=seconds + 300)
        r.update(figures(text))
        fork = FORK_CRASHES.findall(text)
        r["rc"] = rc
    else:  # atheris: no fork mode; a crash ends the run, so restart with its signature set aside
        env = dict(os.environ)
        ignored: list[str] = []
        rc = 0
        while True:
            left = int(seconds - (time.time() - t0))
            if left < 2:
                break
            env["MUSCLERIG_FUZZ_IGNORE"] = ",".join(ignored)
            mark = os.path.getsize(log) if os.path.exists(log) else 0
            rc, text = run(command(target, build, common + [f"-max_total_time={left}"], [corpus, seeds]), log, env=env,
                           timeout=left + 300)
            part = text[mark:]
            f = figures(part)
            r["execs"] += f["execs"]
            r["cov"], r["ft"] = max(r["cov"], f["cov"]), max(r["ft"], f["ft"])
            sig = SIGNATURE.findall(part)
            if rc == 0 or not sig or sig[-1] in ignored or len(ignored) >= 20:
                break
            ignored.append(sig[-1])
        r["signatures"] = ignored
        r["rc"] = rc
    new = [a for a in artifacts(crashes) if a not in before]
    r.update(seconds=round(time.time() - t0, 1), crashes=len([a for a in new if a.startswith("crash-")]),
             timeouts=len([a for a in new if a.startswith("timeout-")]), ooms=len([a for a in new if a.startswith("oom-")]),
             files=new, log=os.path.relpath(log, ROOT))
    return r


def table(results: list[dict], mode: str) -> str:
    lines = [f"| target | reads | {'seeds' if mode == 'smoke' else 'seconds'} | execs | cov | ft | crashes |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in results:
        extra = r.get("seeds") if mode == "smoke" else r["seconds"]
        bad = r["crashes"] + r.get("timeouts", 0) + r.get("ooms", 0)
        lines.append(f"| {r['target']} | {TARGETS[r['target']]} | {extra} | {r['execs']} | {r['cov']} | {r['ft']} | {bad} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mode", choices=["smoke", "fuzz"])
    ap.add_argument("--build", default=os.path.join(ROOT, "build", "fuzz"))
    ap.add_argument("--seconds", type=int, default=120, help="fuzz: the total time, split across the targets")
    ap.add_argument("--only", default="", help="comma-separated targets (default: all)")
    args = ap.parse_args()
    build = os.path.abspath(args.build)
    names = [t for t in args.only.split(",") if t] or list(TARGETS)
    unknown = [t for t in names if t not in TARGETS]
    if unknown:
        ap.error(f"unknown targets {unknown}; known: {', '.join(TARGETS)}")
    os.makedirs(os.path.join(build, "logs"), exist_ok=True)
    per = max(5, args.seconds // len(names))
    results = []
    t0 = time.time()
    for t in names:
        r = smoke(t, build, build) if args.mode == "smoke" else fuzz(t, build, build, per)
        results.append(r)
        bad = r["crashes"] + r.get("timeouts", 0) + r.get("ooms", 0)
        print(f"{t:10s} {r['seconds']:7.1f}s  execs {r['execs']:>9}  cov {r['cov']:>5}  ft {r['ft']:>6}  "
              f"{'CRASH (see ' + r['log'] + ')' if bad or (args.mode == 'smoke' and r['rc']) else 'ok'}", flush=True)
    total = round(time.time() - t0, 1)
    name = "results" if args.mode == "fuzz" else "smoke"
    with open(os.path.join(build, f"{name}.md"), "w") as f:
        f.write(table(results, args.mode) + f"\nTotal {total} s.\n")
    with open(os.path.join(build, f"{name}.json"), "w") as f:
        json.dump({"mode": args.mode, "total_seconds": total, "results": results}, f, indent=1)
    failed = [r["target"] for r in results if r["crashes"] or r.get("timeouts") or r.get("ooms") or
              (args.mode == "smoke" and r["rc"])]
    print(f"{args.mode}: {len(results)} targets in {total} s; " +
          (f"crashes in {', '.join(failed)}: files in {os.path.relpath(build, ROOT)}/crashes/<target>/" if failed else "no crashes"))
    if args.mode == "smoke":  # the plain closing line CI reads
        print(f"fuzz-smoke: {len(results) - len(failed)} passed, {len(failed)} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
