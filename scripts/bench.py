#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""scripts/bench.py — lskit side by side with vdb_tool and OpenVDB.

  scripts/bench.py [--quick] [--thorough] [--build DIR] [--out DIR] [--tmp DIR] [--keep]
                   [--no-profile] [--no-wait] [--only LIST]

Runs the benchmark suite and prints a Markdown table (task, lskit time, anchor time, ratio
lskit/anchor, peak RSS of both, target, met?) with the machine it ran on. Writes the same report
to bench/results.md and every raw number, with the exact command lines, to bench/results.json
(--quick: bench/results-quick.md / .json, so a smoke run never overwrites a full one).

Method: each pair of commands runs once each as a warm-up, then R measured times, alternating
the order (A B, B A, A B, ...) so that drift hits both; the report gives medians. Time is the
wall time of the whole process (start to exit: reading the scene, building, writing the .vdb);
peak RSS is ru_maxrss of that child from wait4(). Before each task the script waits (up to a
minute) while other processes are runnable, and records how many were.

  --quick       smaller sizes and 2 repeats: a smoke run of well under a minute
  --thorough    also run the 10,000-sphere union with a warm-up and R repeats (about half an
                hour: one run of it takes minutes); by default it is measured once per side
  --build DIR   build tree with bin/lskit, bin/bench_sphere, bin/bench_scene
                (default: $LSKIT_BUILD_DIR, else build/)
  --out DIR     where results.md / results.json go (default: bench/)
  --tmp DIR     scratch directory for scenes and outputs (default: a new one under $TMPDIR)
  --keep        keep the scratch directory
  --no-profile  do not run perf on the many-primitives task when it misses its target
  --no-wait     do not wait for other processes to finish before a task
  --only LIST   run only these tasks, e.g. --only 8,9,10 (tasks 1-7 run as one block); the report goes
                to bench/results-only.md / .json and the README is left alone

Task 8 (issue 14): `lskit filter` --offset 0.1, --open/--close 0.03, --smooth mean:2, gaussian:2,
median:1 on the r = 0.5 sphere at voxel 1/100 against vdb_tool's -dilate radius=10, -open/-close
radius=3, -mean iter=2, -gauss iter=2, -median iter=1 on the same .vdb, with the mean ||∇φ| − 1| of
both results (central differences where the stencil is inside the band; needs Debian's pyopenvdb and
numpy, else "—"); and a scene's offset node against building the bigger sphere. Task 9 (issue 15): 1 M particles (scripts/make_particles.py)
in-process against ParticlesToLevelSet (bin/bench_particles), end to end against
vdb_tool -points2ls, and the fitted exponent of time vs particle count 10^3-10^6. Task 10
(issue 16): a repeat node of 20x20x20 spheres at voxel 1/512 against the same spheres written out
in one union. Task 12 (issue 16; 11 is issue 18's MPI row): a box (0.5 x 0.5 x 1) twisted by 90 degrees over its height at
voxel 1/256 against the same box untwisted, end to end. Task 13 (issue 18): `lskit merge` of the 8 pieces of the r = 1
sphere at voxel 1/2048 against the write step of the one-process build of the same grid (its own summary), and the
merge's peak RSS against that build's. Task 14 (issue 18): the r = 1 sphere at voxel 1/4096 (1.26 G
voxels, ~15 GiB in memory) built with --max-memory 6G, out of core into one .vdb: its peak RSS
against the limit, vdb_print reading the file, and 2,000 sample voxels against the exact sphere
(pyopenvdb, which maps the file and loads only the leaves it touches); it takes minutes, ~6 GiB
and ~11 GB of scratch disk (the pieces and the output).

Needs: python3, vdb_tool and vdb_print (libopenvdb-tools), perf (optional, for the profile).
"""
# Standard library only; runs under Debian's /usr/bin/python3. scripts/bench.sh runs this file.
import datetime, filecmp, json, math, os, platform, random, re, shlex, shutil, statistics, subprocess, sys, tempfile, time
import argparse

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def parse_args(argv=None):
    """The options as the dict the suite reads (quick, thorough, keep, profile, wait, build, out, tmp)."""
    p = argparse.ArgumentParser(
        prog="scripts/bench.py", description="lskit side by side with vdb_tool and OpenVDB (see the module docstring "
        "at the top of scripts/bench.py for the method).")
    p.add_argument("--quick", action="store_true", help="smaller sizes and 2 repeats: a smoke run of well under a minute")
    p.add_argument("--thorough", action="store_true",
                   help="also run the 10,000-sphere union with a warm-up and R repeats (about half an hour)")
    p.add_argument("--build", metavar="DIR", default=os.environ.get("LSKIT_BUILD_DIR") or os.path.join(ROOT, "build"),
                   help="build tree with bin/lskit, bin/bench_sphere, bin/bench_scene (default: $LSKIT_BUILD_DIR, else build/)")
    p.add_argument("--out", metavar="DIR", default=os.path.join(ROOT, "bench"),
                   help="where results.md / results.json go (default: bench/)")
    p.add_argument("--tmp", metavar="DIR", default=None,
                   help="scratch directory for scenes and outputs (default: a new one under $TMPDIR)")
    p.add_argument("--keep", action="store_true", help="keep the scratch directory")
    p.add_argument("--no-profile", dest="profile", action="store_false",
                   help="do not run perf on the many-primitives task when it misses its target")
    p.add_argument("--no-wait", dest="wait", action="store_false",
                   help="do not wait for other processes to finish before a task")
    p.add_argument("--only", metavar="LIST", default=None,
                   help="comma-separated tasks to run, e.g. 8,9,10 (tasks 1-7 run together as one block: any of them "
                        "runs all seven; 8: the level-set operations, 9: the particles, 10: a repeat node, 11: MPI ranks, 12: a twist, "
                        "13: the merge of 8 pieces, 14: an out-of-core build under --max-memory)")
    a = p.parse_args(argv)
    only = None
    if a.only:
        only = set(t.strip() for t in a.only.split(",") if t.strip())
        bad = only - set(str(k) for k in range(1, 15))
        if bad: p.error(f"--only: unknown task(s) {', '.join(sorted(bad))}; the tasks are 1 to 14")
        only = sorted(only)  # a list: the options are stored in results.json
    return {"quick": a.quick, "thorough": a.thorough, "keep": a.keep, "profile": a.profile, "wait": a.wait, "only": only,
            "build": os.path.abspath(a.build), "out": os.path.abspath(a.out),
            "tmp": os.path.abspath(a.tmp) if a.tmp else None}


def main(argv=None):
    opt = parse_args(argv)
    if opt["quick"]:
        CFG = dict(mode="quick", repeats=2, warmup=1, t1_n=256, csg_n=128, mesh_n=128, sizes=[64, 128, 256],
                   many_count=500, many_n=256, many_repeats=2, many_warmup=0, many_sub=None, many_sub_repeats=0,
                   split_count=500, profile_count=500, ops_n=50, ops_repeats=1, particles=100000,
                   particle_sizes=[1000, 10000, 100000], particle_repeats=2, repeat_count=6, repeat_n=128,
                   mpi_n=256, mpi_many=500, mpi_repeats=1, twist_n=128, merge_n=256,
                   ooc_n=1024, ooc_limit="400M")
    else:
        CFG = dict(mode="full", repeats=5, warmup=1, t1_n=512, csg_n=256, mesh_n=256, sizes=[128, 256, 512, 1024],
                   many_count=10000, many_n=512, many_repeats=1, many_warmup=0, many_sub=1000, many_sub_repeats=5,
                   split_count=2000, profile_count=2000, ops_n=100, ops_repeats=2, particles=1000000,
                   particle_sizes=[1000, 10000, 100000, 1000000], particle_repeats=3, repeat_count=20, repeat_n=512,
                   mpi_n=1024, mpi_many=10000, mpi_repeats=3, twist_n=256, merge_n=2048,
                   ooc_n=4096, ooc_limit="6G")
        if opt["thorough"]:
            CFG.update(mode="thorough", many_repeats=5, many_warmup=1)
    R, W = CFG["repeats"], CFG["warmup"]
    want = lambda k: opt["only"] is None or str(k) in opt["only"]
    want_old = any(want(k) for k in range(1, 8))
    SEED = 20240611
    HALF_WIDTH = 3

    BIN = os.path.join(opt["build"], "bin")
    LSKIT, BENCH_SPHERE, BENCH_SCENE = (os.path.join(BIN, n) for n in ("lskit", "bench_sphere", "bench_scene"))
    VDB_TOOL, VDB_PRINT, PERF = shutil.which("vdb_tool"), shutil.which("vdb_print"), shutil.which("perf")
    # The benchmark programs are not in the default build (tools/CMakeLists.txt), so an existing one
    # may be older than the sources: build every program the tasks need (a no-op when up to date),
    # and stop if that fails rather than time a stale binary.
    needed = ["lskit_cli"] + (["bench_sphere", "bench_scene"] if want_old else []) \
        + (["bench_particles"] if want(9) else [])
    if os.path.exists(os.path.join(opt["build"], "CMakeCache.txt")):
        print(f"bench.py: building {' '.join(needed)} in {opt['build']}", file=sys.stderr, flush=True)
        built = subprocess.run(["cmake", "--build", opt["build"], "--target", *needed], stdout=subprocess.DEVNULL)
        if built.returncode != 0:
            sys.exit(f"bench.py: building {' '.join(needed)} in {opt['build']} failed (exit {built.returncode})")
    for p, what in ((LSKIT, "lskit"), (BENCH_SPHERE, "bench_sphere"), (BENCH_SCENE, "bench_scene")):
        if what != "lskit" and not want_old: continue  # tasks 8 to 11 need lskit (and bench_particles) only
        if not os.access(p, os.X_OK):
            sys.exit(f"bench.py: {p} is missing: build first (cmake -S {ROOT} -B {opt['build']} -G Ninja "
                     f"-DCMAKE_BUILD_TYPE=Release && cmake --build {opt['build']} --target lskit bench_sphere bench_scene bench_particles) "
                     f"or pass --build DIR")
    if not VDB_TOOL or not VDB_PRINT:
        sys.exit("bench.py: vdb_tool / vdb_print not found (Debian: apt-get install libopenvdb-tools)")

    TMP = opt["tmp"] or tempfile.mkdtemp(prefix="lskit-bench-")
    os.makedirs(TMP, exist_ok=True)
    os.makedirs(opt["out"], exist_ok=True)
    T_START = time.time()

    def log(msg):
        print(f"[{time.time() - T_START:6.1f}s] {msg}", file=sys.stderr, flush=True)

    def tmp(name):
        return os.path.join(TMP, name)

    # ---------------------------------------------------------------------------------------------
    # Running and measuring

    def others_running(samples=6, dt=0.1):
        """Mean number of runnable processes other than this one (from /proc/stat procs_running)."""
        vals = []
        for _ in range(samples):
            with open("/proc/stat") as f:
                for line in f:
                    if line.startswith("procs_running"):
                        vals.append(max(0, int(line.split()[1]) - 1))
            time.sleep(dt)
        return statistics.mean(vals)

    WAIT = {"per_task": 10 if opt["quick"] else 45, "budget": 15 if opt["quick"] else 150, "spent": 0.0}

    def wait_quiet():
        """Waits until nothing else is runnable, at most WAIT['per_task'] s per task and WAIT['budget']
    s per suite; returns the number of other runnable processes it saw last."""
        r = others_running()
        if not opt["wait"]: return r
        t0 = time.time()
        limit = min(WAIT["per_task"], WAIT["budget"] - WAIT["spent"])
        if r > 0.5 and limit > 0:
            log(f"  {r:.1f} other process(es) runnable: waiting up to {limit:.0f} s")
        while r > 0.5 and time.time() - t0 < limit:
            time.sleep(2)
            r = others_running()
        WAIT["spent"] += time.time() - t0
        return r

    def run_once(cmd, remove=()):
        """Runs cmd; returns dict(s, rss_kib, cpu_s, rc, err). Output files in `remove` are deleted first."""
        for f in remove:
            if os.path.exists(f): os.remove(f)
        with open(tmp("stdout.txt"), "wb") as out, open(tmp("stderr.txt"), "wb") as err:
            t0 = time.perf_counter()
            p = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=out, stderr=err)
            _, status, ru = os.wait4(p.pid, 0)
            t = time.perf_counter() - t0
        p.returncode = rc = os.waitstatus_to_exitcode(status)
        res = {"s": t, "rss_kib": ru.ru_maxrss, "cpu_s": ru.ru_utime + ru.ru_stime, "rc": rc}
        if rc != 0:
            with open(tmp("stderr.txt"), errors="replace") as f:
                res["err"] = f.read().strip()[-500:]
        return res

    def summarize(runs):
        ok = [r for r in runs if r["rc"] == 0]
        if not ok or len(ok) != len(runs):
            return {"ok": False, "runs": runs, "err": next((r.get("err", "") for r in runs if r["rc"] != 0), "")}
        ts = [r["s"] for r in ok]
        return {"ok": True, "runs": runs, "median_s": statistics.median(ts), "min_s": min(ts), "max_s": max(ts),
                "median_rss_kib": statistics.median([r["rss_kib"] for r in ok]),
                "median_cpu_s": statistics.median([r["cpu_s"] for r in ok])}

    def measure_pair(label, a, b, repeats=None, warmup=None):
        """a, b: dict(cmd=[...], out=[files]). Warm-up, then alternate A B / B A."""
        repeats = R if repeats is None else repeats
        warmup = W if warmup is None else warmup
        busy = wait_quiet()
        log(f"{label}: {warmup} warm-up + {repeats} alternated run(s) per side")
        for _ in range(warmup):
            run_once(a["cmd"], a.get("out", ()))
            run_once(b["cmd"], b.get("out", ()))
        ra, rb = [], []
        for k in range(repeats):
            order = [(a, ra), (b, rb)] if k % 2 == 0 else [(b, rb), (a, ra)]
            for side, sink in order:
                sink.append(run_once(side["cmd"], side.get("out", ())))
        sa, sb = summarize(ra), summarize(rb)
        sa["cmd"], sb["cmd"] = shlex.join(a["cmd"]), shlex.join(b["cmd"])
        if sa["ok"] and sb["ok"]:
            log(f"  lskit {sa['median_s']:.3f} s, anchor {sb['median_s']:.3f} s, ratio {sa['median_s'] / sb['median_s']:.3f}")
        return sa, sb, {"others_runnable_at_start": busy, "repeats": repeats, "warmup": warmup}

    def measure_one(label, a, repeats=None, warmup=None):
        repeats = R if repeats is None else repeats
        warmup = W if warmup is None else warmup
        busy = wait_quiet()
        log(f"{label}: {warmup} warm-up + {repeats} run(s)")
        for _ in range(warmup): run_once(a["cmd"], a.get("out", ()))
        s = summarize([run_once(a["cmd"], a.get("out", ())) for _ in range(repeats)])
        s["cmd"] = shlex.join(a["cmd"])
        if s["ok"]: log(f"  {s['median_s']:.3f} s")
        return s, {"others_runnable_at_start": busy, "repeats": repeats, "warmup": warmup}

    def capture(cmd, timeout=None):
        return subprocess.run(cmd, stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=timeout)

    def vdb_info(path):
        """Active voxels and file codec from vdb_print -l, and the file size."""
        info = {"file": path}
        if not os.path.exists(path): return info
        info["bytes"] = os.path.getsize(path)
        out = capture([VDB_PRINT, "-l", path]).stdout
        m = re.search(r"Number of active voxels:\s*([\d,]+)", out)
        if m: info["active_voxels"] = int(m.group(1).replace(",", ""))
        m = re.search(r"file_compression:\s*(.+)", out)
        if m: info["compression"] = m.group(1).strip()
        return info

    # ---------------------------------------------------------------------------------------------
    # Machine

    def machine_info():
        info = {"nproc": os.cpu_count(), "affinity_cpus": len(os.sched_getaffinity(0)),
                "kernel": platform.release(), "python": platform.python_version()}
        try:
            with open("/proc/cpuinfo") as f:
                m = re.search(r"model name\s*:\s*(.+)", f.read())
                info["cpu"] = m.group(1).strip() if m else platform.processor()
        except OSError: pass
        try:
            with open("/proc/meminfo") as f:
                m = re.search(r"MemTotal:\s*(\d+) kB", f.read())
                info["mem_gib"] = round(int(m.group(1)) / 2**20, 1)
        except OSError: pass
        info["loadavg_start"] = os.getloadavg()
        git = capture(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"])
        dirty = capture(["git", "-C", ROOT, "status", "--porcelain", "--", "lib", "tools"]).stdout.strip()
        info["git_commit"] = (git.stdout.strip() or "?") + (" + uncommitted changes in lib/ or tools/" if dirty else "")
        info["lskit_version"] = capture([LSKIT, "--version"]).stdout.strip()
        vt = capture([VDB_TOOL, "-version"])
        m = re.search(r"(\d+\.\d+\.\d+)", vt.stdout + vt.stderr)
        info["vdb_tool_version"] = f"vdb_tool {m.group(1)}" if m else "vdb_tool ?"
        libs = capture(["ldd", LSKIT]).stdout + capture(["ldd", VDB_TOOL]).stdout
        info["libopenvdb"] = sorted(set(os.path.realpath(m) for m in re.findall(r"=> (\S*libopenvdb\S*)", libs)))
        # Filesystem of the scratch directory (a .vdb write goes through it; lskit also fsyncs).
        best, fstype = "", "?"
        with open("/proc/mounts") as f:
            for line in f:
                parts = line.split()
                if len(parts) >= 3 and (TMP + "/").startswith(parts[1].rstrip("/") + "/") and len(parts[1]) > len(best):
                    best, fstype = parts[1], parts[2]
        info["scratch_dir"], info["scratch_fs"] = TMP, fstype
        return info

    # ---------------------------------------------------------------------------------------------
    # Inputs

    def write_json(name, obj):
        path = tmp(name)
        with open(path, "w") as f: json.dump(obj, f)
        return path

    def sphere_scene(n, radius=1.0):
        return write_json(f"sphere_{n}.json", {"lskit": 1, "voxel_size": 1.0 / n, "half_width": HALF_WIDTH,
                                               "name": "sphere", "shape": {"type": "sphere", "radius": radius}})

    def two_sphere_scene(op, n):
        return write_json(f"{op}_{n}.json", {"lskit": 1, "voxel_size": 1.0 / n, "half_width": HALF_WIDTH, "name": op,
            "shape": {"type": op, "children": [{"type": "sphere", "radius": 1.0, "center": [-0.5, 0, 0]},
                                               {"type": "sphere", "radius": 1.0, "center": [0.5, 0, 0]}]}})

    def vs_arg(n):
        return repr(1.0 / n)  # 1/2^k is exact in decimal

    def vt_sphere(n, r=1.0, c=(0, 0, 0)):
        return ["-sphere", f"radius={r!r}", f"center=({c[0]!r},{c[1]!r},{c[2]!r})", f"voxel={vs_arg(n)}", f"width={HALF_WIDTH}"]

    def random_spheres(count):
        """count spheres, radius uniform in [0.02, 0.05], centre uniform so the ball lies in the unit
    cube; numbers rounded to 6 decimals so both tools read exactly the same text."""
        rng = random.Random(SEED)
        out = []
        for _ in range(count):
            r = round(rng.uniform(0.02, 0.05), 6)
            out.append((r, tuple(round(rng.uniform(r, 1 - r), 6) for _ in range(3))))
        return out

    def many_inputs(spheres, n, tag):
        scene = write_json(f"many_{tag}.json", {"lskit": 1, "voxel_size": 1.0 / n, "half_width": HALF_WIDTH, "name": "many",
            "shape": {"type": "union", "children": [{"type": "sphere", "radius": r, "center": list(c)} for r, c in spheres]}})
        cfg = tmp(f"many_{tag}.cfg")
        vt_version = capture([VDB_TOOL, "-version"])
        m = re.search(r"(\d+\.\d+\.\d+)", vt_version.stdout + vt_version.stderr)
        header = m.group(1) if m else "10.6.1"
        with open(cfg, "w") as f:
            f.write(f"vdb_tool {header}\n")  # vdb_tool -config wants its version on the first line
            for k, (r, c) in enumerate(spheres):
                f.write(" ".join(vt_sphere(n, r, c)) + "\n")
                if k: f.write("-union rebuild=0\n")
        return scene, cfg

    # Verbs that may be missing from an older build. `lskit VERB --help` alone is no test: CLI11 handles
    # --help before it rejects the unknown positional, so it exits 0 for any VERB. A verb exists when
    # the top-level help lists it as a subcommand and `lskit VERB --help` succeeds.
    # Task 3 is measured twice: like for like (positions and faces only, as vdb_tool writes: row 3)
    # and with lskit's default per-vertex normals (40 % more bytes: row 3b).
    LSKIT_MESH = lambda src, dst: [LSKIT, "mesh", src, "-o", dst, "--no-normals", "--quiet"]
    LSKIT_MESH_NORMALS = lambda src, dst: [LSKIT, "mesh", src, "-o", dst, "--quiet"]
    LSKIT_CURVATURE = lambda src, dst: [LSKIT, "analyze", src, "-o", dst, "--grids", "mean_curvature", "--quiet"]

    def lskit_has_verb(verb):
        top = capture([LSKIT, "--help"]).stdout
        listed = re.search(rf"^\s+{re.escape(verb)}\s", top.split("Subcommands:", 1)[-1], re.M) is not None
        rc = capture([LSKIT, verb, "--help"]).returncode
        return listed and rc == 0, {"listed_in_help": listed, "verb_help_exit_code": rc}

    # ---------------------------------------------------------------------------------------------
    # perf: where lskit's time goes. One run with --threads 1 so that every sample is on the main
    # thread and the call graph (DWARF unwinding; libopenvdb has no frame pointers) attributes it to
    # the lskit and OpenVDB entry points; perf report --no-inline keeps the report fast.

    PERF_INCLUSIVE = [
        ("lskit::loadScene (read, parse and validate the JSON)", r"lskit::loadScene"),
        ("lskit::rasterize (one grid per sphere)", r"lskit::rasterize\b"),
        ("lskit::csgCombine → openvdb::tools::csgUnion", r"lskit::csgCombine"),
        ("  csgUnion's composite walk (DynamicNodeManager::foreachTopDown, CsgUnionOp)", r"openvdb::v\d+_\d+::tree::DynamicNodeManager<"),
        ("tools::pruneLevelSet (inside csgUnion when prune=true, or once at the end)", r"openvdb::v\d+_\d+::tools::pruneLevelSet<"),
        ("lskit::writeVdb (compress, write, fsync, rename)", r"lskit::writeVdb"),
    ]

    def perf_profile(cmd, label):
        if not PERF: return {"error": "perf not found"}
        data = tmp("perf.data")
        log(f"{label}: perf record --call-graph dwarf (single-threaded run)")
        r = capture([PERF, "record", "-F", "250", "--call-graph", "dwarf,16384", "-o", data, "--"] + cmd)
        if r.returncode != 0: return {"error": (r.stderr or r.stdout).strip()[-400:]}
        base = [PERF, "report", "-i", data, "--no-inline", "--stdio", "-g", "none", "--sort", "symbol", "--percent-limit", "0.05"]
        inc = capture(base + ["--children"]).stdout
        rows = []
        for line in inc.splitlines():
            m = re.match(r"\s*([\d.]+)%\s+([\d.]+)%\s+\[[.k]\]\s+(.*)$", line)
            if m: rows.append((float(m.group(1)), float(m.group(2)), re.sub(r"(\s+-)*\s*$", "", m.group(3))))
        inclusive = {}
        for name, rx in PERF_INCLUSIVE:
            hits = [c for c, _, sym in rows if re.match(rx, sym)]
            inclusive[name] = max(hits) if hits else 0.0
        selfrows = sorted(((sp, sym) for _, sp, sym in rows), reverse=True)
        short = lambda sym: re.sub(r"openvdb::v\d+_\d+::", "", sym)
        top = [{"self_pct": p, "symbol": (short(s)[:150] + "…") if len(short(s)) > 150 else short(s)} for p, s in selfrows[:8]]
        return {"cmd": shlex.join(cmd), "inclusive_pct": inclusive, "top_self": top}

    # ---------------------------------------------------------------------------------------------
    # The suite

    MACHINE = machine_info()
    log(f"mode {CFG['mode']}: {R} measured run(s) after {W} warm-up; scratch {TMP} ({MACHINE['scratch_fs']})")
    rows, raw, notes = [], {}, []

    def fmt_s(x): return "—" if x is None else (f"{x:.3f}" if x < 10 else f"{x:.1f}")
    def fmt_rss(k): return "—" if k is None else f"{k / 1024:.0f} MiB"
    def fmt_vox(v): return "—" if v is None else f"{v:,}"

    def add_row(no, task, lskit=None, anchor_name="—", anchor=None, target=None, note="", voxels=(None, None),
                lskit_text=None, anchor_text=None, short=None):
        ls = lskit["median_s"] if lskit and lskit.get("ok") else None
        an = anchor["median_s"] if anchor and anchor.get("ok") else None
        ratio = ls / an if ls is not None and an else None
        met = None if ratio is None or target is None else ratio <= target
        rows.append({"no": no, "task": task, "short": short or task, "lskit_s": ls, "anchor": anchor_name, "anchor_s": an, "ratio": ratio,
                     "target": target, "met": met,
                     "lskit_rss_kib": lskit.get("median_rss_kib") if lskit and lskit.get("ok") else None,
                     "anchor_rss_kib": anchor.get("median_rss_kib") if anchor and anchor.get("ok") else None,
                     "voxels": list(voxels), "note": note, "lskit_text": lskit_text, "anchor_text": anchor_text,
                     "lskit_error": lskit.get("err") if lskit and not lskit.get("ok") else None,
                     "anchor_error": anchor.get("err") if anchor and not anchor.get("ok") else None})

    scaling, fits = [], {}
    if want_old:
        # --- 1. sphere r = 1, end to end and in-process -----------------------------------------------
        n1 = CFG["t1_n"]
        scene1 = sphere_scene(n1)
        l_out, v_out = tmp("t1_lskit.vdb"), tmp("t1_vdbtool.vdb")
        A = {"cmd": [LSKIT, "build", scene1, "-o", l_out, "--quiet"], "out": [l_out]}
        B = {"cmd": [VDB_TOOL] + vt_sphere(n1) + ["-write", v_out], "out": [v_out]}
        la, vb, meta = measure_pair(f"1. sphere r=1 at 1/{n1}, end to end", A, B)
        li, vi = vdb_info(l_out), vdb_info(v_out)
        raw["1_sphere_end_to_end"] = {"lskit": la, "vdb_tool": vb, "meta": meta, "lskit_file": li, "vdb_tool_file": vi}
        add_row("1", f"sphere r=1, voxel 1/{n1}, band ±3: build + write .vdb (end to end)", la, "vdb_tool -sphere -write",
                vb, 0.5, voxels=(li.get("active_voxels"), vi.get("active_voxels")), short="sphere end to end")
        # One more run of each, not timed, for the tools' own split of the time (build vs write).
        def parse_ms(text, what):
            m = re.search(re.escape(what) + r"[^\n]*? \.\.\. completed in ([^\n]*)", text)
            if not m: return None
            t = m.group(1)
            m2 = re.search(r"\(([\d.]+)ms\)", t) or re.search(r"^([\d.]+) milliseconds", t)
            return float(m2.group(1)) / 1000 if m2 else None
        lv = capture([LSKIT, "build", scene1, "-o", l_out])
        vv = capture(B["cmd"])
        vv.stdout += vv.stderr
        m = re.search(r"built in ([\d.eE+-]+) s, ([\d.eE+-]+) s", lv.stdout)
        t1split = {"lskit_build_s": float(m.group(1)) if m else None, "lskit_total_s": float(m.group(2)) if m else None,
                   "vdb_tool_sphere_s": parse_ms(vv.stdout, "Create sphere"), "vdb_tool_write_s": parse_ms(vv.stdout, "Writing VDB grid(s) to file named")}
        raw["1_sphere_end_to_end"]["self_reported_split"] = t1split
        split_note = ""
        if t1split["lskit_build_s"] is not None and t1split["vdb_tool_write_s"] is not None:
            split_note = (f"as the tools report it (one extra run): lskit builds in {t1split['lskit_build_s']:.2f} s and spends "
                          f"{t1split['lskit_total_s'] - t1split['lskit_build_s']:.2f} s reading the scene and writing; vdb_tool: sphere "
                          f"{t1split['vdb_tool_sphere_s']:.2f} s, write {t1split['vdb_tool_write_s']:.2f} s")
            rows[-1]["note"] = split_note
        codec_l, codec_v = li.get("compression", "?"), vi.get("compression", "?")
        notes.append(f"File codec (vdb_print -l, file_compression): lskit writes **{codec_l}** (its default, OpenVDB's default codec), "
                     f"vdb_tool -write writes **{codec_v}** (its default codec); "
                     + ("the same codec on both sides." if codec_l == codec_v else "**they differ**: compare with care.")
                     + f" File sizes for task 1: lskit {li.get('bytes', 0) / 2**20:.1f} MiB, vdb_tool {vi.get('bytes', 0) / 2**20:.1f} MiB.")

        # 1c. The same with the uncompressed active-values codec on both sides (lskit build --codec active,
        # vdb_tool -write codec=active): full-precision level-set values barely compress (their low mantissa
        # bits are noise), so this is the codec that costs least to write; compared like with like.
        l_out_c, v_out_c = tmp("t1c_lskit.vdb"), tmp("t1c_vdbtool.vdb")
        A = {"cmd": [LSKIT, "build", scene1, "-o", l_out_c, "--quiet", "--codec", "active"], "out": [l_out_c]}
        B = {"cmd": [VDB_TOOL] + vt_sphere(n1) + ["-write", "codec=active", v_out_c], "out": [v_out_c]}
        la, vb, meta = measure_pair(f"1c. sphere r=1 at 1/{n1}, end to end, codec active both sides", A, B)
        lic, vic = vdb_info(l_out_c), vdb_info(v_out_c)
        raw["1c_sphere_end_to_end_codec_active"] = {"lskit": la, "vdb_tool": vb, "meta": meta, "lskit_file": lic,
                                                    "vdb_tool_file": vic}
        add_row("1c", f"sphere r=1, voxel 1/{n1}, band ±3, end to end, both writing codec \"active\" (no blosc)", la,
                "vdb_tool -sphere -write codec=active", vb, 0.5, voxels=(lic.get("active_voxels"), vic.get("active_voxels")),
                short="sphere end to end, codec active",
                note=f"file codec {lic.get('compression', '?')} / {vic.get('compression', '?')}; sizes "
                     f"{lic.get('bytes', 0) / 2**20:.1f} / {vic.get('bytes', 0) / 2**20:.1f} MiB")

        busy = wait_quiet()
        log(f"1. sphere in-process: bench_sphere {n1} {R} --json")
        r = capture([BENCH_SPHERE, str(n1), str(R), "--json"])
        try:
            bs = json.loads(r.stdout.strip().splitlines()[-1])
        except Exception:
            bs = {"error": (r.stderr or r.stdout)[-500:]}
        bs["cmd"] = shlex.join([BENCH_SPHERE, str(n1), str(R), "--json"])
        bs["others_runnable_at_start"] = busy
        raw["1_sphere_in_process"] = bs
        if "lskit_s" in bs:
            add_row("1b", f"sphere r=1, voxel 1/{n1}, in-process: lskit::rasterize vs tools::createLevelSetSphere",
                    {"ok": True, "median_s": bs["lskit_s"]}, "createLevelSetSphere", {"ok": True, "median_s": bs["openvdb_s"]},
                    0.2, voxels=(bs.get("lskit_voxels"), bs.get("openvdb_voxels")),
                    note=f"bench_sphere, median of {R} after a warm-up; largest value difference {bs.get('max_diff_voxels', 0):.1e} voxel",
                    short="sphere in-process")

        # --- 2. union and difference of two overlapping spheres --------------------------------------
        n2 = CFG["csg_n"]
        left, right = vt_sphere(n2, 1.0, (-0.5, 0.0, 0.0)), vt_sphere(n2, 1.0, (0.5, 0.0, 0.0))
        for no2, op, vt_op in (("2a", "union", ["-union", "vdb=1,0", "rebuild=0"]), ("2b", "difference", ["-difference", "vdb=1,0", "rebuild=0"])):
            sc = two_sphere_scene(op, n2)
            lo, vo = tmp(f"t2_{op}_lskit.vdb"), tmp(f"t2_{op}_vdbtool.vdb")
            A = {"cmd": [LSKIT, "build", sc, "-o", lo, "--quiet"], "out": [lo]}
            B = {"cmd": [VDB_TOOL] + left + right + vt_op + ["-write", vo], "out": [vo]}
            la, vb, meta = measure_pair(f"2. {op} of two spheres at 1/{n2}", A, B)
            li, vi = vdb_info(lo), vdb_info(vo)
            raw[f"2_{op}"] = {"lskit": la, "vdb_tool": vb, "meta": meta, "lskit_file": li, "vdb_tool_file": vi}
            add_row(no2, f"{op} of two r=1 spheres at x=∓0.5, voxel 1/{n2} (end to end)", la,
                    f"vdb_tool -{op} rebuild=0", vb, 0.5, voxels=(li.get("active_voxels"), vi.get("active_voxels")), short=op)
            if op == "union":
                ro = tmp("t2_union_rebuild.vdb")
                C = {"cmd": [VDB_TOOL] + left + right + ["-union", "vdb=1,0", "-write", ro], "out": [ro]}
                rb, meta = measure_one("2. union, vdb_tool default rebuild=1 (reference)", C)
                ri = vdb_info(ro)
                raw["2_union_vdb_tool_rebuild1"] = {"vdb_tool": rb, "meta": meta, "file": ri}
                if rb.get("ok") and vb.get("ok"):
                    same = ri.get("active_voxels") == vi.get("active_voxels")
                    notes.append(f"vdb_tool's CSG rebuilds the level set by default (`rebuild=true`). For the union of task 2 "
                                 f"that took {rb['median_s']:.3f} s against {vb['median_s']:.3f} s with `rebuild=0` "
                                 f"({rb['median_s'] / vb['median_s']:.1f}×), and the result had "
                                 f"{'the same' if same else 'a different'} active voxel count "
                                 f"({fmt_vox(ri.get('active_voxels'))} vs {fmt_vox(vi.get('active_voxels'))}). The anchor is timed "
                                 f"with `rebuild=0`. `vdb=1,0` makes the first sphere A (vdb_tool's default `vdb=0,1` "
                                 f"subtracts the older grid from the newer).")

        # --- 3. and 4. mesh to PLY, mean curvature -----------------------------------------------------
        nm = CFG["mesh_n"]
        mesh_in = tmp(f"mesh_input_{nm}.vdb")
        capture([LSKIT, "build", sphere_scene(nm), "-o", mesh_in, "--quiet"])
        for no, verb, label, vt_args, ext, lskit_cmd in (
                ("3", "mesh", "mesh to PLY (positions and faces, as vdb_tool)", ["-ls2mesh"], "ply", LSKIT_MESH),
                ("3b", "mesh", "mesh to PLY with lskit's gradient normals", ["-ls2mesh"], "ply", LSKIT_MESH_NORMALS),
                ("4", "analyze", "mean curvature", ["-curvature"], "vdb", LSKIT_CURVATURE)):
            has, probe = lskit_has_verb(verb)
            vo = tmp(f"t{no}_vdbtool.{ext}")
            B = {"cmd": [VDB_TOOL, "-read", mesh_in] + vt_args + ["-write", vo], "out": [vo]}
            task = f"{label} of the r=1 sphere at 1/{nm} (read .vdb, write .{ext})"
            if has:
                lo = tmp(f"t{no}_lskit.{ext}")
                A = {"cmd": lskit_cmd(mesh_in, lo), "out": [lo]}
                la, vb, meta = measure_pair(f"{no}. {label}", A, B)
                raw[f"{no}_{verb}"] = {"lskit": la, "vdb_tool": vb, "meta": meta, "probe": probe}
                note = "" if la.get("ok") else (f"`lskit {verb}` exists but `{la['cmd']}` failed: adjust LSKIT_"
                                                f"{'MESH' if verb == 'mesh' else 'CURVATURE'} in scripts/bench.py")
                add_row(no, task, la, f"vdb_tool {' '.join(vt_args)}", vb, 1.0, note=note)
            else:
                vb, meta = measure_one(f"{no}. {label} (vdb_tool only: no `lskit {verb}` yet)", B)
                raw[f"{no}_{verb}"] = {"vdb_tool": vb, "meta": meta, "probe": probe}
                add_row(no, task, None, f"vdb_tool {' '.join(vt_args)}", vb, None, lskit_text=f"not yet implemented in lskit (`lskit {verb}`)",
                        note="measured automatically once the verb exists")

        # --- 5. scaling --------------------------------------------------------------------------------
        scaling = []
        for n in CFG["sizes"]:
            if n == n1 and raw["1_sphere_end_to_end"]["lskit"].get("ok"):
                t1 = raw["1_sphere_end_to_end"]
                la, vb, li, vi = t1["lskit"], t1["vdb_tool"], t1["lskit_file"], t1["vdb_tool_file"]
                log(f"5. scaling 1/{n}: reusing task 1")
            else:
                sc = sphere_scene(n)
                lo, vo = tmp(f"t5_{n}_lskit.vdb"), tmp(f"t5_{n}_vdbtool.vdb")
                A = {"cmd": [LSKIT, "build", sc, "-o", lo, "--quiet"], "out": [lo]}
                B = {"cmd": [VDB_TOOL] + vt_sphere(n) + ["-write", vo], "out": [vo]}
                la, vb, meta = measure_pair(f"5. scaling: sphere at 1/{n}", A, B)
                li, vi = vdb_info(lo), vdb_info(vo)
                for f in (lo, vo):
                    if os.path.exists(f): os.remove(f)
            scaling.append({"n": n, "voxel_size": 1.0 / n, "lskit": la, "vdb_tool": vb,
                            "lskit_voxels": li.get("active_voxels"), "vdb_tool_voxels": vi.get("active_voxels")})

        def slope(xs, ys):
            lx, ly = [math.log(x) for x in xs], [math.log(y) for y in ys]
            mx, my = statistics.mean(lx), statistics.mean(ly)
            return sum((a - mx) * (b - my) for a, b in zip(lx, ly)) / sum((a - mx) ** 2 for a in lx)

        fits = {}
        ok = [s for s in scaling if s["lskit"].get("ok") and s["vdb_tool"].get("ok")]
        if len(ok) >= 2:
            for side in ("lskit", "vdb_tool"):
                ns = [s["n"] for s in ok]
                ts = [s[side]["median_s"] for s in ok]
                vox = [s[f"{side}_voxels"] or 1 for s in ok]
                rss = [s[side]["median_rss_kib"] for s in ok]
                fits[side] = {"time_vs_resolution": slope(ns, ts), "time_vs_voxels": slope(vox, ts),
                              "rss_vs_voxels": slope(vox, rss),
                              "time_vs_resolution_top_two": slope(ns[-2:], ts[-2:])}
        raw["5_scaling"] = {"sizes": scaling, "fits": fits}
        if fits:
            e = fits["lskit"]["time_vs_resolution"]
            rows.append({"no": "5", "short": "scaling exponent", "task": f"scaling: sphere at voxel 1/{', 1/'.join(str(s['n']) for s in ok)}, fitted exponent of "
                         f"time vs resolution (least squares of log t vs log N)", "lskit_s": None, "anchor": "vdb_tool -sphere",
                         "anchor_s": None, "ratio": None, "target": 2.2, "met": e <= 2.2, "lskit_rss_kib": None,
                         "anchor_rss_kib": None, "voxels": [None, None], "note": "exponent, not a ratio; see the scaling table",
                         "lskit_text": f"exponent {e:.2f}", "anchor_text": f"exponent {fits['vdb_tool']['time_vs_resolution']:.2f}",
                         "exponent_target": True})

        # --- 6. many primitives --------------------------------------------------------------------------
        count, n6 = CFG["many_count"], CFG["many_n"]
        spheres = random_spheres(count)
        scene6, cfg6 = many_inputs(spheres, n6, str(count))
        lo, vo = tmp("t6_lskit.vdb"), tmp("t6_vdbtool.vdb")
        A = {"cmd": [LSKIT, "build", scene6, "-o", lo, "--quiet"], "out": [lo]}
        B = {"cmd": [VDB_TOOL, "-config", cfg6, "-write", vo], "out": [vo]}
        la, vb, meta = measure_pair(f"6. union of {count:,} random spheres at 1/{n6}", A, B,
                                    repeats=CFG["many_repeats"], warmup=CFG["many_warmup"])
        li, vi = vdb_info(lo), vdb_info(vo)
        raw["6_many"] = {"lskit": la, "vdb_tool": vb, "meta": meta, "lskit_file": li, "vdb_tool_file": vi,
                         "seed": SEED, "count": count}
        runs_note = ("" if CFG["mode"] != "full" else
                     f"{CFG['many_repeats']} run per side, no warm-up: one run takes minutes (--thorough: {R} after a warm-up)")
        add_row("6", f"union of {count:,} random spheres (r 0.02–0.05 in the unit cube, seed {SEED}), voxel 1/{n6}", la,
                "vdb_tool -config (sphere, union rebuild=0 per sphere)", vb, 0.01 if count >= 10000 else 0.2, voxels=(li.get("active_voxels"), vi.get("active_voxels")),
                note=runs_note, short=f"{count:,} spheres")
        if CFG["many_sub"]:
            sub = CFG["many_sub"]
            scene6s, cfg6s = many_inputs(spheres[:sub], n6, str(sub))
            lo2, vo2 = tmp("t6s_lskit.vdb"), tmp("t6s_vdbtool.vdb")
            A2 = {"cmd": [LSKIT, "build", scene6s, "-o", lo2, "--quiet"], "out": [lo2]}
            B2 = {"cmd": [VDB_TOOL, "-config", cfg6s, "-write", vo2], "out": [vo2]}
            la2, vb2, meta2 = measure_pair(f"6b. union of the first {sub:,} of those spheres", A2, B2, repeats=CFG["many_sub_repeats"])
            li2, vi2 = vdb_info(lo2), vdb_info(vo2)
            raw["6b_many_subset"] = {"lskit": la2, "vdb_tool": vb2, "meta": meta2, "lskit_file": li2, "vdb_tool_file": vi2, "count": sub}
            # Issue 15's targets: 10,000 spheres ≤ 0.01×, their first 1,000 ≤ 0.05× (the quick
            # mode's 500 spheres at 1/256 keep the round-one ≤ 0.2×).
            add_row("6b", f"the same, first {sub:,} spheres only", la2, "vdb_tool -config", vb2, 0.05 if sub >= 1000 else 0.2,
                    voxels=(li2.get("active_voxels"), vi2.get("active_voxels")), short=f"{sub:,} spheres")

        # Where lskit's time goes: split (bench_scene --split) and, on a miss, perf.
        sc_split = many_inputs(spheres[:CFG["split_count"]], n6, f"split{CFG['split_count']}")[0]
        busy = wait_quiet()
        log(f"6. split of the build of {CFG['split_count']:,} spheres: bench_scene --split")
        r = capture([BENCH_SCENE, sc_split, "1", "--split", "--json"])
        try:
            split = json.loads(r.stdout.strip().splitlines()[-1])
        except Exception:
            split = {"error": (r.stderr or r.stdout)[-500:]}
        split["cmd"] = shlex.join([BENCH_SCENE, sc_split, "1", "--split", "--json"])
        split["others_runnable_at_start"] = busy
        raw["6_split"] = split
        missed6 = any(row["no"] in ("6", "6b") and row["met"] is False for row in rows)
        if opt["profile"] and missed6:
            sc_prof = many_inputs(spheres[:CFG["profile_count"]], n6, f"prof{CFG['profile_count']}")[0]
            raw["6_profile"] = perf_profile([LSKIT, "build", sc_prof, "-o", tmp("t6_prof.vdb"), "--quiet", "--threads", "1"],
                                            f"6. profile of lskit build, {CFG['profile_count']:,} spheres")

        # --- 7. lskit only: the ellipsoid and the quadric gallery ---------------------------------------
        if "ellipsoid_s" in bs:
            add_row("7", f"ellipsoid (1, 0.7, 0.4), voxel 1/{n1}, exact quadric distance, in-process", {"ok": True, "median_s": bs["ellipsoid_s"]},
                    voxels=(bs.get("ellipsoid_voxels"), None),
                    note=f"{bs['ellipsoid_voxels'] / bs['ellipsoid_s'] / 1e6:.1f} M voxels/s; SIMD {bs.get('quadric_simd', '?')}; bench_sphere")
            # Issue 3's targets are per active voxel: against lskit's sphere and against createLevelSetSphere.
            ns = bs["ns_per_voxel"]
            for no, anchor_name, key, target in (("7a", "lskit sphere, per voxel", "lskit_sphere", 2.0),
                                                 ("7b", "createLevelSetSphere, per voxel", "openvdb_sphere", 1.0)):
                add_row(no, f"ellipsoid (1, 0.7, 0.4) at 1/{n1}: time per active voxel", {"ok": True, "median_s": ns["lskit_ellipsoid"] * 1e-9},
                        anchor_name, {"ok": True, "median_s": ns[key] * 1e-9}, target,
                        lskit_text=f"{ns['lskit_ellipsoid']:.1f} ns", anchor_text=f"{ns[key]:.1f} ns",
                        note="the same bench_sphere run", short=f"ellipsoid per voxel vs {anchor_name.split(',')[0]}")
        gallery = os.path.join(ROOT, "data", "scenes", "quadric_gallery.json")
        busy = wait_quiet()
        log(f"7. quadric gallery in-process: bench_scene {gallery} {R} --json")
        r = capture([BENCH_SCENE, gallery, str(R), "--json"])
        try:
            gq = json.loads(r.stdout.strip().splitlines()[-1])
        except Exception:
            gq = {"error": (r.stderr or r.stdout)[-500:]}
        gq["cmd"] = shlex.join([BENCH_SCENE, gallery, str(R), "--json"])
        gq["others_runnable_at_start"] = busy
        go = tmp("t7_gallery.vdb")
        ge, meta = measure_one("7. quadric gallery end to end", {"cmd": [LSKIT, "build", gallery, "-o", go, "--quiet"], "out": [go]})
        raw["7_quadric_gallery"] = {"in_process": gq, "end_to_end": ge, "meta": meta}
        if "build_s" in gq:
            add_row("7", f"quadric_gallery.json at its own voxel size {gq['voxel_size']:g}, in-process buildScene",
                    {"ok": True, "median_s": gq["build_s"]}, voxels=(int(gq["active_voxels"]), None),
                    note=f"{gq['voxels_per_s'] / 1e6:.1f} M voxels/s; {gq['leaf_shapes']} shapes, {gq['csg_operations']} CSG ops; bench_scene")
        if ge.get("ok"):
            add_row("7", "quadric_gallery.json, `lskit build` end to end", ge,
                    voxels=(int(gq["active_voxels"]) if "active_voxels" in gq else None, None),
                    note=(f"{gq['active_voxels'] / ge['median_s'] / 1e6:.1f} M voxels/s end to end" if "active_voxels" in gq else ""))

    # |∇φ| − 1 of a level set, for task 8's rows (the issue asks the smoothing's to be no worse than
    # vdb_tool's): central differences over the active voxels with |φ| < background − 1.5 voxels
    # (the stencil inside the band), by Debian's pyopenvdb and numpy in a child /usr/bin/python3
    # (this script itself uses the standard library only); None when those are not installed.
    GRAD_ERROR_CODE = r"""
import json, sys, numpy as np, pyopenvdb as vdb
path = sys.argv[1]
g = vdb.read(path, vdb.readAllGridMetadata(path)[0].name)
bg, h = g.background, g.transform.voxelSize()[0]
lo, hi = g.evalActiveVoxelBoundingBox()
lo = tuple(x - 2 for x in lo); hi = tuple(x + 2 for x in hi)
a = np.empty(tuple(b - a + 1 for a, b in zip(lo, hi)), dtype=np.float32)
g.copyToArray(a, ijk=lo)
c = a[1:-1, 1:-1, 1:-1].astype(np.float64)
gx = a[2:, 1:-1, 1:-1] - a[:-2, 1:-1, 1:-1]; gy = a[1:-1, 2:, 1:-1] - a[1:-1, :-2, 1:-1]; gz = a[1:-1, 1:-1, 2:] - a[1:-1, 1:-1, :-2]
e = np.sqrt(gx.astype(np.float64) ** 2 + gy.astype(np.float64) ** 2 + gz.astype(np.float64) ** 2)[np.abs(c) < bg - 1.5 * h] / (2 * h) - 1
print(json.dumps({"voxels": int(e.size), "mean_abs": float(np.abs(e).mean()), "mean": float(e.mean()),
                  "max_abs": float(np.abs(e).max())}))
"""
    def grad_error(path):
        if not os.path.exists(path) or not os.access("/usr/bin/python3", os.X_OK): return None
        r = capture(["/usr/bin/python3", "-c", GRAD_ERROR_CODE, path], timeout=300)
        try: return json.loads(r.stdout) if r.returncode == 0 else None
        except ValueError: return None
    def fmt_grad(ge): return "—" if not ge else f"{ge['mean_abs']:.4f} (max {ge['max_abs']:.3f})"

    # --- 8. level-set operations (issue 14) on the sphere r = 0.5 at voxel 1/ops_n ------------------
    # One input .vdb for both tools (lskit build of the sphere); each lskit filter option against the
    # vdb_tool command of the same radius in voxels, in the same run. vdb_tool's morphology takes
    # seconds a run, so these rows use ops_repeats runs a side after no warm-up.
    if want(8):
        no = CFG["ops_n"]
        ops_in = tmp(f"t8_sphere_{no}.vdb")
        capture([LSKIT, "build", write_json(f"t8_sphere_{no}.json", {"lskit": 1, "voxel_size": 1.0 / no, "half_width": HALF_WIDTH,
                 "name": "surface", "shape": {"type": "sphere", "radius": 0.5}}), "-o", ops_in, "--quiet"])
        vox = lambda world: round(world * no)  # vdb_tool's radii are in voxels
        for no8, label, lskit_ops, vt_ops, target in (
                ("8a", "offset 0.1 (10 voxels)", ["--offset", "0.1"], ["-dilate", f"radius={vox(0.1)}"], 0.05),
                ("8b", "open 0.03 (3 voxels)", ["--open", "0.03"], ["-open", f"radius={vox(0.03)}"], 0.1),
                ("8c", "close 0.03 (3 voxels)", ["--close", "0.03"], ["-close", f"radius={vox(0.03)}"], 0.1),
                ("8d", "smooth mean:2", ["--smooth", "mean:2"], ["-mean", "iter=2"], 0.5),
                ("8e", "smooth gaussian:2", ["--smooth", "gaussian:2"], ["-gauss", "iter=2"], 0.5),
                ("8f", "smooth median:1", ["--smooth", "median:1"], ["-median", "iter=1"], 0.5)):
            lo, vo = tmp(f"t{no8}_lskit.vdb"), tmp(f"t{no8}_vdbtool.vdb")
            A = {"cmd": [LSKIT, "filter", ops_in, "-o", lo, "--quiet"] + lskit_ops, "out": [lo]}
            B = {"cmd": [VDB_TOOL, "-read", ops_in] + vt_ops + ["-write", vo], "out": [vo]}
            la, vb, meta = measure_pair(f"{no8}. {label} of the r=0.5 sphere at 1/{no}", A, B,
                                        repeats=CFG["ops_repeats"], warmup=0)
            li, vi = vdb_info(lo), vdb_info(vo)
            lg, vg = grad_error(lo), grad_error(vo)
            raw[f"{no8}_level_set_op"] = {"lskit": la, "vdb_tool": vb, "meta": meta, "lskit_file": li, "vdb_tool_file": vi,
                                          "grad_error": {"lskit": lg, "vdb_tool": vg}}
            add_row(no8, f"`lskit filter {' '.join(lskit_ops)}` of the r=0.5 sphere at 1/{no} (read, filter, write)", la,
                    f"vdb_tool {' '.join(vt_ops)}", vb, target, voxels=(li.get("active_voxels"), vi.get("active_voxels")),
                    note=f"{CFG['ops_repeats']} run(s) a side, no warm-up; mean ||∇φ|−1| lskit {fmt_grad(lg)}, "
                         f"vdb_tool {fmt_grad(vg)}", short=label)
        # In a scene: the offset node of a primitive against building the offset primitive directly.
        sc_off = write_json("t8g_offset.json", {"lskit": 1, "voxel_size": 1.0 / no, "half_width": HALF_WIDTH, "name": "surface",
                            "shape": {"type": "offset", "distance": 0.1, "child": {"type": "sphere", "radius": 0.5}}})
        sc_big = write_json("t8g_big.json", {"lskit": 1, "voxel_size": 1.0 / no, "half_width": HALF_WIDTH, "name": "surface",
                            "shape": {"type": "sphere", "radius": 0.6}})
        lo, bo = tmp("t8g_offset.vdb"), tmp("t8g_big.vdb")
        la, lb, meta = measure_pair(f"8g. scene offset 0.1 of a sphere vs the r=0.6 sphere at 1/{no}",
                                    {"cmd": [LSKIT, "build", sc_off, "-o", lo, "--quiet"], "out": [lo]},
                                    {"cmd": [LSKIT, "build", sc_big, "-o", bo, "--quiet"], "out": [bo]})
        li, bi = vdb_info(lo), vdb_info(bo)
        raw["8g_scene_offset"] = {"lskit": la, "vdb_tool": lb, "meta": meta, "lskit_file": li, "anchor_file": bi}
        add_row("8g", f"scene: offset 0.1 of the r=0.5 sphere vs building the r=0.6 sphere, 1/{no} (end to end)", la,
                "lskit build (sphere r=0.6)", lb, 1.3, voxels=(li.get("active_voxels"), bi.get("active_voxels")),
                short="scene offset vs the bigger sphere")

    # --- 9. particles (issue 15): 1 M spheres from a binary PLY -------------------------------------
    # make_particles.py writes the particles (radius 1.5-3 voxels of 1/1024, in a ball of radius
    # 0.3); bench_particles times lskit's one-pass union against ParticlesToLevelSet in-process;
    # end to end `lskit build` of a spheres node against vdb_tool -points2ls, both reading the
    # same x y z file with one radius (the mean, 2.25 voxels: vdb_tool takes one; the file with
    # radii would override the node's radius); the scaling fit over particle counts (in-process).
    BENCH_PARTICLES = os.path.join(BIN, "bench_particles")
    if want(9) and not os.access(BENCH_PARTICLES, os.X_OK):
        notes.append(f"Task 9 skipped: {BENCH_PARTICLES} is missing (build the bench_particles target).")
    elif want(9):
        vs9 = 1.0 / 1024
        make = os.path.join(ROOT, "scripts", "make_particles.py")
        def particles(count, xyz=False):
            path = tmp(f"pts_{count}{'_xyz' if xyz else ''}.ply")
            if not os.path.exists(path):
                capture([sys.executable, make, str(count), path] + (["--no-radius"] if xyz else []))
            return path
        def bench_particles(path, repeats, skip_openvdb=False):
            cmd = [BENCH_PARTICLES, path, "--voxel", repr(vs9), "--half-width", str(HALF_WIDTH), "--repeats", str(repeats)]
            if skip_openvdb: cmd.append("--skip-openvdb")
            busy = wait_quiet()
            log(f"9. {shlex.join(cmd)}")
            r = capture(cmd)
            try:
                out = json.loads(r.stdout[r.stdout.index("{"):])
            except Exception:
                out = {"error": (r.stderr or r.stdout)[-500:]}
            out["cmd"], out["others_runnable_at_start"] = shlex.join(cmd), busy
            return out
        count = CFG["particles"]
        pts, pts_xyz = particles(count), particles(count, xyz=True)
        bp = bench_particles(pts, CFG["particle_repeats"])
        raw["9_particles_in_process"] = bp
        if "lskit_s" in bp:
            add_row("9a", f"{count:,} particles (r 1.5–3 voxels, ball r=0.3), voxel 1/1024, in-process: one-pass union vs "
                    f"ParticlesToLevelSet", {"ok": True, "median_s": bp["lskit_s"]}, "ParticlesToLevelSet",
                    {"ok": True, "median_s": bp["openvdb_s"]}, 0.25, voxels=(bp.get("lskit_active"), bp.get("openvdb_active")),
                    note=f"bench_particles, median of {CFG['particle_repeats']} after a warm-up, each side's previous grid freed before "
                         f"its clock starts (so both reuse freed memory); the warm-up runs, on fresh memory from the system: "
                         f"lskit {bp.get('lskit_cold_s', float('nan')):.3f} s, ParticlesToLevelSet {bp.get('openvdb_cold_s', float('nan')):.3f} s "
                         f"({bp.get('lskit_cold_s', float('nan')) / max(bp.get('openvdb_cold_s', float('nan')), 1e-9):.3f}); ParticlesToLevelSet skipped "
                         f"{bp.get('openvdb_skipped_small', '?')} small particle(s); lskit grid {bp['lskit_mem_bytes'] / 2**20:.0f} MiB",
                    short=f"{count:,} particles in-process")
        sc9 = write_json(f"t9_particles_{count}.json", {"lskit": 1, "voxel_size": vs9, "half_width": HALF_WIDTH, "name": "particles",
                         "shape": {"type": "spheres", "file": pts_xyz, "radius": 2.25 * vs9}})
        lo, vo = tmp("t9_lskit.vdb"), tmp("t9_vdbtool.vdb")
        A = {"cmd": [LSKIT, "build", sc9, "-o", lo, "--quiet"], "out": [lo]}
        B = {"cmd": [VDB_TOOL, "-read", pts_xyz, "-points2ls", f"voxel={vs9!r}", "radius=2.25", f"width={HALF_WIDTH}",
                     "-write", vo], "out": [vo]}
        la, vb, meta = measure_pair(f"9b. {count:,} particles end to end", A, B, repeats=CFG["particle_repeats"], warmup=0)
        li, vi = vdb_info(lo), vdb_info(vo)
        raw["9b_particles_end_to_end"] = {"lskit": la, "vdb_tool": vb, "meta": meta, "lskit_file": li, "vdb_tool_file": vi}
        mem_note = ""
        if la.get("ok") and "lskit_mem_bytes" in bp:
            mem_note = (f"; lskit peak RSS {la['median_rss_kib'] * 1024 / bp['lskit_mem_bytes']:.2f}× the in-process grid's memory "
                        f"(radii 1.5–3 voxels; target ≤ 2×)")
        add_row("9b", f"{count:,} particles from a binary PLY, `lskit build` (spheres node) end to end", la,
                "vdb_tool -read -points2ls radius=2.25 -write", vb, 0.5, voxels=(li.get("active_voxels"), vi.get("active_voxels")),
                note=f"both sides read the x y z file with one radius (the mean, 2.25 voxels) for all{mem_note}; "
                     f"{CFG['particle_repeats']} run(s) a side, no warm-up", short=f"{count:,} particles end to end")
        sizes, times = [], []
        for n in CFG["particle_sizes"]:
            b = bench_particles(particles(n), CFG["particle_repeats"], skip_openvdb=True)
            raw.setdefault("9c_particle_scaling", []).append(dict(b, count=n))
            if "lskit_s" in b and b["lskit_s"] > 0:
                sizes.append(n)
                times.append(b["lskit_s"])
        if len(sizes) >= 2:
            lx, ly = [math.log(x) for x in sizes], [math.log(y) for y in times]
            mx, my = statistics.mean(lx), statistics.mean(ly)
            e = sum((a - mx) * (b - my) for a, b in zip(lx, ly)) / sum((a - mx) ** 2 for a in lx)
            rows.append({"no": "9c", "short": "particle scaling exponent",
                         "task": f"particles: in-process time vs count {sizes[0]:,}–{sizes[-1]:,} at voxel 1/1024, fitted exponent",
                         "lskit_s": None, "anchor": "—", "anchor_s": None, "ratio": None, "target": 1.1, "met": e <= 1.1,
                         "lskit_rss_kib": None, "anchor_rss_kib": None, "voxels": [None, None],
                         "note": "times " + ", ".join(f"{n:,}: {t:.3f} s" for n, t in zip(sizes, times)),
                         "lskit_text": f"exponent {e:.2f}", "anchor_text": "—", "exponent_target": True})

    def lskit_pair(no, key, names, scene_a, scene_b, label, task, anchor, target, short):
        """One row: `lskit build` of scene_a against `lskit build` of scene_b, end to end, alternated.
        names: (this side's, the other side's) short names, for the scratch files and results.json."""
        out_a, out_b = tmp(f"t{no}_{names[0]}.vdb"), tmp(f"t{no}_{names[1]}.vdb")
        A = {"cmd": [LSKIT, "build", scene_a, "-o", out_a, "--quiet"], "out": [out_a]}
        B = {"cmd": [LSKIT, "build", scene_b, "-o", out_b, "--quiet"], "out": [out_b]}
        la, lb, meta = measure_pair(label, A, B)
        ia, ib = vdb_info(out_a), vdb_info(out_b)
        raw[key] = {"lskit": la, names[1]: lb, "meta": meta, "lskit_file": ia, f"{names[1]}_file": ib}
        add_row(str(no), task, la, anchor, lb, target, voxels=(ia.get("active_voxels"), ib.get("active_voxels")), short=short)

    # --- 10. patterns (issue 16): a repeat node against the same copies written out in one union ----
    if want(10):
        rc, rn = CFG["repeat_count"], CFG["repeat_n"]
        spacing, radius = 1.0 / rc, 0.4 / rc
        sphere8 = {"type": "sphere", "radius": radius}
        rep8 = write_json(f"repeat_{rc}_{rn}.json", {"lskit": 1, "voxel_size": 1.0 / rn, "half_width": HALF_WIDTH, "name": "repeat",
            "shape": {"type": "repeat", "spacing": [spacing] * 3, "count": [rc] * 3, "child": sphere8}})
        copies = [dict(sphere8, transform={"translate": [(i - 0.5 * (rc - 1)) * spacing, (j - 0.5 * (rc - 1)) * spacing,
                                                         (k - 0.5 * (rc - 1)) * spacing]})
                  for k in range(rc) for j in range(rc) for i in range(rc)]
        uni8 = write_json(f"repeat_union_{rc}_{rn}.json", {"lskit": 1, "voxel_size": 1.0 / rn, "half_width": HALF_WIDTH,
            "name": "repeat", "shape": {"type": "union", "children": copies}})
        lskit_pair(10, "10_repeat", ("repeat", "union"), rep8, uni8,
                   f"10. repeat of {rc}x{rc}x{rc} spheres at 1/{rn} vs the same spheres in one union",
                   f"repeat of {rc}×{rc}×{rc} spheres (r {radius:g}, spacing {spacing:g}), voxel 1/{rn}: end to end",
                   "lskit, the same spheres as one union node", 1.2, "repeat vs union")

    # --- 11. MPI (issue 18): `mpirun -np 2 lskit build` against one process ---------------------------
    # 2 ranks of --threads 1 against 1 process of --threads 1 (the distribution's efficiency) and of
    # --threads 2 (the same cores used by threads instead of ranks), end to end (mpirun's start-up
    # included), loopback only; the split (rasterization on the ranks, the serial gather and write
    # on rank 0) from one more run's summary. The 10,000-sphere scene of task 6 lies in the unit
    # cube, inside one 4096³ root node at 1/512 (the pieces cut it between its 128³ nodes), and the
    # same spheres centred on the origin (8 root nodes) are measured too.
    MPIRUN = shutil.which("mpirun")
    if want(11) and not MPIRUN:
        notes.append("Task 11 skipped: mpirun is missing (Debian: apt-get install openmpi-bin libopenmpi-dev, then rebuild).")
    elif want(11):
        # --bind-to none: OpenMPI binds each rank to one core by default, which on a loaded shared
        # machine pins a rank behind another process while the one-process anchor moves freely.
        # One machine: the bytes travel through shared memory (btl vader), not TCP over loopback
        # (whose sends of the 1/1024 sphere's 171 MiB piece took 1.1 s); pml ob1 skips probing
        # UCX and libfabric at MPI_Init (0.9 s → 0.5 s of start-up per rank, measured at load 7.5).
        mpi = [MPIRUN, "--oversubscribe", "--allow-run-as-root", "--bind-to", "none", "--mca", "btl", "self,vader",
               "--mca", "pml", "ob1"]
        n11, reps = CFG["mpi_n"], CFG["mpi_repeats"]
        spheres11 = random_spheres(CFG["mpi_many"])
        centred = [(r, tuple(round(x - 0.5, 6) for x in c)) for r, c in spheres11]
        scenes11 = (("11a", f"sphere r=1, voxel 1/{n11}", sphere_scene(n11), f"sphere 1/{n11}"),
                    ("11b", f"union of {len(spheres11):,} random spheres of task 6 (unit cube: one root node), voxel 1/512",
                     many_inputs(spheres11, 512, f"mpi{len(spheres11)}")[0], f"{len(spheres11):,} spheres"),
                    ("11c", f"the same {len(spheres11):,} spheres centred on the origin (8 root nodes), voxel 1/512",
                     many_inputs(centred, 512, f"mpic{len(spheres11)}")[0], f"{len(spheres11):,} centred spheres"))
        def split_of(cmd):
            r = capture(cmd)
            m = re.search(r"time: build ([\d.]+) (ms|s) \(slowest rank\), serialize ([\d.]+) (ms|s) \(slowest rank\), "
                          r"gather and write ([\d.]+) (ms|s)", r.stdout)
            if not m: return {"error": (r.stderr or r.stdout)[-500:]}
            sec = lambda v, u: float(v) / (1000 if u == "ms" else 1)
            out = {"build_s": sec(m[1], m[2]), "serialize_s": sec(m[3], m[4]), "write_s": sec(m[5], m[6]), "summary": r.stdout.strip()}
            w = re.search(r"rank 0 waited ([\d.]+) (ms|s) for the other ranks' bytes \(their sends: ([\d.]+) (ms|s)", r.stdout)
            if w: out.update(wait_s=sec(w[1], w[2]), send_s=sec(w[3], w[4]))
            return out
        for no, label, scene, short in scenes11:
            mo, oo = tmp(f"t{no}_mpi.vdb"), tmp(f"t{no}_one.vdb")
            A = {"cmd": mpi + ["-np", "2", LSKIT, "build", scene, "-o", mo, "--quiet", "--threads", "1"], "out": [mo]}
            B1 = {"cmd": [LSKIT, "build", scene, "-o", oo, "--quiet", "--threads", "1"], "out": [oo]}
            B2 = {"cmd": [LSKIT, "build", scene, "-o", oo, "--quiet", "--threads", "2"], "out": [oo]}
            la, b1, meta1 = measure_pair(f"{no}. {label}: 2 ranks x 1 thread vs 1 process x 1 thread", A, B1, repeats=reps, warmup=0)
            # filecmp reads in blocks: reading both files whole would grow this process by their size, and
            # every later child would report at least that as its peak RSS (Linux carries a forked
            # process's high-water mark across exec).
            same = os.path.exists(mo) and os.path.exists(oo) and filecmp.cmp(mo, oo, shallow=False)
            la2, b2, meta2 = measure_pair(f"{no}. {label}: 2 ranks x 1 thread vs 1 process x 2 threads", A, B2, repeats=reps, warmup=0)
            split = split_of([c for c in A["cmd"] if c != "--quiet"])
            li = vdb_info(mo)
            raw[f"{no}_mpi"] = {"mpi": la, "one_thread": b1, "mpi_again": la2, "two_threads": b2, "meta": [meta1, meta2],
                                "split": split, "identical": same, "file": li}
            sp = (f"split (one more run): build {split['build_s']:.2f} s on the slowest rank, serialize {split['serialize_s']:.2f} s, "
                  f"gather and write on rank 0 {split['write_s']:.2f} s (overlapping the serialization: rank 0 writes its own leaves while "
                  f"the other rank compresses its)" if "build_s" in split else "split: not parsed")
            if "wait_s" in split:
                sp += f" (of which waiting for the other rank's bytes {split['wait_s']:.2f} s; its sends {split['send_s']:.2f} s)"
            add_row(f"{no}", f"{label}: `mpirun -np 2` × `--threads 1` vs 1 process `--threads 1`, end to end", la,
                    "lskit build --threads 1", b1, 0.6, voxels=(li.get("active_voxels"), None),
                    note=f"{reps} run(s) a side; files {'identical (cmp)' if same else 'DIFFER'}; {sp}", short=f"MPI 2×1 vs 1×1, {short}")
            add_row(f"{no}′", f"{label}: `mpirun -np 2` × `--threads 1` vs 1 process `--threads 2`, end to end", la2,
                    "lskit build --threads 2", b2, 1.1, voxels=(li.get("active_voxels"), None),
                    note=f"{reps} run(s) a side", short=f"MPI 2×1 vs 1×2, {short}")
    # --- 12. warps (issue 16): a twisted box against the same box untwisted ----------------------
    if want(12):
        tn = CFG["twist_n"]
        box11 = {"type": "box", "size": [0.5, 0.5, 1.0]}
        tw11 = write_json(f"twist_{tn}.json", {"lskit": 1, "voxel_size": 1.0 / tn, "half_width": HALF_WIDTH, "name": "twist",
            "shape": {"type": "twist", "angle": 90.0, "child": box11}})
        bx11 = write_json(f"twist_box_{tn}.json", {"lskit": 1, "voxel_size": 1.0 / tn, "half_width": HALF_WIDTH, "name": "twist",
            "shape": box11})
        lskit_pair(12, "12_twist", ("twist", "box"), tw11, bx11,
                   f"12. box twisted by 90 degrees over its height at 1/{tn} vs the box untwisted",
                   f"box 0.5×0.5×1 twisted by 90° over its height, voxel 1/{tn}: end to end (rasterize + redistance)",
                   "lskit, the same box untwisted", 3.0, "twist vs box")

    # --- 13. the streaming merge (issue 18): 8 pieces against writing the grid in one piece --------
    # The pieces are built first (not timed); the merge is timed end to end (3 runs) against the
    # write step of the one-process build (its summary's "write" time, one run: the build holds
    # the whole grid, 3.7 GiB at 1/2048), and its peak RSS against that build's.
    if want(13):
        mn = CFG["merge_n"]
        scene13 = sphere_scene(mn)
        pieces13 = [tmp(f"t13_piece{i}.vdb") for i in range(8)]
        whole13, merged13 = tmp("t13_whole.vdb"), tmp("t13_merged.vdb")
        log(f"13. sphere 1/{mn}: the one-process build (once) and its 8 pieces")
        one = run_once([LSKIT, "build", scene13, "-o", whole13], [whole13])
        with open(tmp("stdout.txt"), errors="replace") as f:
            m13 = re.search(r"write ([\d.]+) (ms|s)", f.read())
        write_s = (float(m13[1]) / (1000 if m13[2] == "ms" else 1)) if m13 else None
        built = all(run_once([LSKIT, "build", scene13, "-o", p, "-q", "--shard", f"{i}/8"], [p])["rc"] == 0
                    for i, p in enumerate(pieces13))
        if one["rc"] != 0 or not built or write_s is None:
            notes.append("Task 13 failed: " + (one.get("err") or "a piece's build failed or the build's summary has no write time"))
        else:
            ms, meta13 = measure_one(f"13. lskit merge of the 8 pieces of the sphere at 1/{mn}",
                                     {"cmd": [LSKIT, "merge", *pieces13, "-o", merged13, "-q"], "out": [merged13]},
                                     repeats=3, warmup=0)
            same = os.path.exists(merged13) and filecmp.cmp(whole13, merged13, shallow=False)
            anchor13 = {"ok": True, "median_s": write_s, "median_rss_kib": one["rss_kib"]}
            raw["13_merge"] = {"merge": ms, "whole_build": one, "write_s": write_s, "identical": same, "meta": meta13}
            rss_ratio = ms["median_rss_kib"] / one["rss_kib"] if ms.get("ok") and one["rss_kib"] else None
            add_row("13", f"`lskit merge` of the 8 pieces of the sphere r=1 at voxel 1/{mn} vs the write step of the one-process build",
                    ms, "write step of lskit build (its summary)", anchor13, 1.2, voxels=(vdb_info(merged13).get("active_voxels"), None),
                    note=(f"merge 3 runs; the build once; files {'identical (cmp)' if same else 'DIFFER'}; peak RSS merge / build "
                          + (f"{rss_ratio:.3f} (target ≤ 0.3: {'met' if rss_ratio <= 0.3 else 'not met'})" if rss_ratio else "—")),
                    short=f"merge of 8 pieces, sphere 1/{mn}")

    # --- 14. out of core (issue 18): a build bigger than --max-memory, streamed into one file --------
    # The r = 1 sphere at voxel 1/ooc_n with --max-memory ooc_limit: lskit builds it piece by piece
    # and streams the pieces into the one output. Checked: the exit status, the summary's "out of
    # core", the peak RSS (wait4's ru_maxrss, what /usr/bin/time -v reports) against the limit,
    # vdb_print reading the file, and the values at sample voxels against the exact sphere (by
    # Debian's pyopenvdb, whose read maps the file and loads only the leaves it touches).
    SAMPLE_CODE = r"""
import json, math, random, sys, pyopenvdb as vdb
path, n, count = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
g = vdb.read(path, vdb.readAllGridMetadata(path)[0].name)
acc, h, rnd, worst, checked = g.getConstAccessor(), 1.0 / n, random.Random(7), 0.0, 0
for _ in range(count):
    z, t = rnd.uniform(-1, 1), rnd.uniform(0, 2 * math.pi)
    d = (math.sqrt(1 - z * z) * math.cos(t), math.sqrt(1 - z * z) * math.sin(t), z)
    r = 1.0 + rnd.uniform(-2.5, 2.5) * h
    ijk = tuple(int(round(c * r * n)) for c in d)
    value, active = acc.probeValue(ijk)
    if not active: continue
    exact = math.sqrt(sum((c * h) ** 2 for c in ijk)) - 1.0
    worst, checked = max(worst, abs(value - exact) / h), checked + 1
print(json.dumps({"checked": checked, "max_error_voxels": worst}))
"""
    if want(14):
        on, limit = CFG["ooc_n"], CFG["ooc_limit"]
        scene14, out14 = sphere_scene(on), tmp("t14_ooc.vdb")
        busy = wait_quiet()
        log(f"14. sphere 1/{on} out of core under --max-memory {limit}")
        r14 = run_once([LSKIT, "build", scene14, "-o", out14, "--max-memory", limit], [out14])
        with open(tmp("stdout.txt"), errors="replace") as f:
            summary14 = f.read()
        limit_kib = float(limit[:-1]) * {"K": 1, "M": 1024, "G": 1024 ** 2}[limit[-1]]
        pieces = re.search(r"out of core, in (\d+) pieces", summary14)
        info14 = vdb_info(out14) if r14["rc"] == 0 else {}
        sample = None
        if r14["rc"] == 0 and os.access("/usr/bin/python3", os.X_OK):
            rs = capture(["/usr/bin/python3", "-c", SAMPLE_CODE, out14, str(on), "2000"], timeout=900)
            try: sample = json.loads(rs.stdout) if rs.returncode == 0 else {"error": rs.stderr[-300:]}
            except ValueError: sample = {"error": rs.stdout[-300:]}
        rss_ok = r14["rc"] == 0 and r14["rss_kib"] <= limit_kib
        values_ok = bool(sample) and sample.get("checked", 0) > 0 and sample.get("max_error_voxels", 1) <= 1e-3
        readable = bool(info14.get("active_voxels"))
        raw["14_out_of_core"] = {"run": r14, "summary": summary14[-500:], "vdb_print": info14, "sample": sample,
                                 "limit": limit, "others_runnable_at_start": busy}
        if r14["rc"] != 0 or os.path.exists(out14) is False:
            notes.append("Task 14 failed: " + (r14.get("err") or "no output"))
        res14 = {"ok": r14["rc"] == 0, "median_s": r14["s"], "median_rss_kib": r14["rss_kib"]}
        add_row("14", f"sphere r=1, voxel 1/{on}, `lskit build --max-memory {limit}`: out of core into one .vdb (end to end)",
                res14, "—", None, None, voxels=(info14.get("active_voxels"), None),
                lskit_text=f"{r14['s']:.1f} s; peak RSS {fmt_rss(r14['rss_kib'])}",
                note=(f"{pieces[1] if pieces else '?'} pieces; vdb_print {'reads it' if readable else 'FAILED'}; "
                      + (f"{sample['checked']} sample voxels within {sample['max_error_voxels']:.1e} voxel of the exact sphere"
                         if sample and "checked" in sample else f"sample check failed: {sample}")
                      + "; 1 run"),
                short=f"out of core, sphere 1/{on}")
        rows[-1].update(exponent_target=True, target=f"{limit} peak RSS", met=rss_ok and values_ok and readable,
                        lskit_text=f"peak RSS {fmt_rss(r14['rss_kib'])} ({r14['s']:.1f} s)")
        if os.path.exists(out14) and not opt["keep"]: os.remove(out14)

    # ---------------------------------------------------------------------------------------------
    # Report

    MACHINE["loadavg_end"] = os.getloadavg()
    MACHINE["waited_for_quiet_s"] = round(WAIT["spent"], 1)
    elapsed = time.time() - T_START
    when = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")

    def table():
        head = ("| # | task | lskit (s) | anchor | anchor (s) | lskit / anchor | target | met | peak RSS lskit | "
                "peak RSS anchor | active voxels lskit / anchor | notes |")
        out = [head, "|" + "---|" * 12]
        for row in rows:
            if row.get("exponent_target"):
                tgt, met = f"≤ {row['target']}", "yes" if row["met"] else "**no**"
                ratio = "—"
            else:
                tgt = f"≤ {row['target']}" if row["target"] is not None else "—"
                met = "—" if row["met"] is None else ("yes" if row["met"] else "**no**")
                ratio = f"{row['ratio']:.3f}" if row["ratio"] is not None else "—"
            ls = row.get("lskit_text") or (fmt_s(row["lskit_s"]) if not row.get("lskit_error") else "failed")
            an = row.get("anchor_text") or (fmt_s(row["anchor_s"]) if not row.get("anchor_error") else "failed")
            vox = "—" if row["voxels"] == [None, None] else " / ".join(fmt_vox(v) for v in row["voxels"] if v is not None)
            note = row["note"]
            for side in ("lskit", "anchor"):
                if row.get(f"{side}_error"): note += f" {side} failed: `{row[f'{side}_error'].splitlines()[-1][:120]}`"
            out.append(f"| {row['no']} | {row['task']} | {ls} | {row['anchor']} | {an} | {ratio} | {tgt} | {met} | "
                       f"{fmt_rss(row['lskit_rss_kib'])} | {fmt_rss(row['anchor_rss_kib'])} | {vox} | {note.strip()} |")
        return "\n".join(out)

    def scaling_table():
        out = ["| voxel size | active voxels | lskit (s) | lskit ns/voxel | lskit peak RSS | lskit RSS bytes/voxel | "
               "vdb_tool (s) | vdb_tool peak RSS | lskit / vdb_tool |", "|" + "---|" * 9]
        for s in scaling:
            l, v = s["lskit"], s["vdb_tool"]
            if not (l.get("ok") and v.get("ok")): continue
            vox = s["lskit_voxels"] or 0
            out.append(f"| 1/{s['n']} | {fmt_vox(vox)} | {fmt_s(l['median_s'])} | {l['median_s'] / max(vox, 1) * 1e9:.0f} | "
                       f"{fmt_rss(l['median_rss_kib'])} | {l['median_rss_kib'] * 1024 / max(vox, 1):.0f} | {fmt_s(v['median_s'])} | "
                       f"{fmt_rss(v['median_rss_kib'])} | {l['median_s'] / v['median_s']:.3f} |")
        if fits:
            f, g = fits["lskit"], fits["vdb_tool"]
            out.append("")
            out.append(f"Fitted exponents (least squares of log y vs log x over all sizes): time vs resolution N = 1/voxel: "
                       f"lskit **{f['time_vs_resolution']:.2f}**, vdb_tool {g['time_vs_resolution']:.2f} "
                       f"(between the two finest sizes: lskit {f['time_vs_resolution_top_two']:.2f}, vdb_tool "
                       f"{g['time_vs_resolution_top_two']:.2f}); time vs active voxels: lskit {f['time_vs_voxels']:.2f}, "
                       f"vdb_tool {g['time_vs_voxels']:.2f}; peak RSS vs active voxels: lskit {f['rss_vs_voxels']:.2f}, "
                       f"vdb_tool {g['rss_vs_voxels']:.2f}. A narrow band has ~N² voxels, so ~2 is the expected exponent; "
                       f"the fixed cost of a process (start, openvdb::initialize) pulls the all-sizes fit below it.")
        return "\n".join(out)

    def many_section():
        out = []
        s = raw.get("6_split", {})
        if "split" in s:
            sp = s["split"]
            k = sp["children"]
            out.append(f"In-process, the first {k:,} spheres ({s['active_voxels']:,.0f} active voxels; `bench_scene --split`, one run "
                       f"each). lskit's own buildScene against three ways to combine the same sphere grids with the public API, "
                       f"each streaming (rasterize a sphere, combine it, next):")
            out.append("")
            out.append("| how | total (s) | rasterize (s) | combine (s) | same grid |")
            out.append("|---|---|---|---|---|")
            if "build_s" in s:
                out.append(f"| **lskit::buildScene** (what `lskit build` runs) | {s['build_s']:.3f} | — | — | — |")
            out.append(f"| naive left fold: acc = csgUnion(acc, g) with OpenVDB's default prune=true, which prunes the whole "
                       f"accumulator after every composite | {sp['naive_total_s']:.3f} | {sp['rasterize_s']:.3f} | {sp['combine_s']:.3f} | (reference) |")
            out.append(f"| left fold with prune=false, one pruneLevelSet at the end | {sp['prune_once_total_s']:.3f} | "
                       f"{sp['prune_once_total_s'] - sp['prune_once_combine_s']:.3f} | {sp['prune_once_combine_s']:.3f} | "
                       f"{'yes' if sp['prune_once_same'] else 'NO'} |")
            if "pairwise_total_s" in sp:
                out.append(f"| balanced pairwise reduction (binary counter, O(log n) grids alive), prune once | {sp['pairwise_total_s']:.3f} | "
                           f"{sp['pairwise_total_s'] - sp['pairwise_combine_s']:.3f} | {sp['pairwise_combine_s']:.3f} | "
                           f"{'yes' if sp['pairwise_same'] else 'NO'} |")
        elif s:
            out.append(f"bench_scene --split failed: `{s.get('error', '')[-200:]}`")
        p = raw.get("6_profile")
        if p and "inclusive_pct" in p:
            out.append("")
            out.append(f"perf, one single-threaded run (`{p['cmd']}`), share of all samples including callees:")
            out.append("")
            out.append("| function | inclusive |")
            out.append("|---|---|")
            for g, v in p["inclusive_pct"].items():
                out.append(f"| {g} | {v:.1f} % |")
            out.append("")
            out.append("Hottest functions by self time: " + "; ".join(f"{t['self_pct']:.1f} % `{t['symbol'][:100]}`" for t in p["top_self"][:5]))
        elif p:
            out.append(f"perf profile not available: {p.get('error', '')}")
        elif not opt["profile"]:
            out.append("")
            out.append("(perf profile skipped: --no-profile)")
        else:
            out.append("")
            out.append("(no perf profile: task 6 met its target)")
        return "\n".join(out)

    def commands_section():
        out = []
        def add(label, c):
            if c: out.append(f"- {label}: `{c}`")
        for key, val in raw.items():
            if not isinstance(val, dict): continue
            for side in ("lskit", "vdb_tool", "in_process", "end_to_end"):
                if isinstance(val.get(side), dict) and val[side].get("cmd"): add(f"{key} {side}", val[side]["cmd"])
            if val.get("cmd"): add(key, val["cmd"])
            if key == "5_scaling":
                for s in val["sizes"]:
                    add(f"5_scaling 1/{s['n']} lskit", s["lskit"].get("cmd"))
                    add(f"5_scaling 1/{s['n']} vdb_tool", s["vdb_tool"].get("cmd"))
        return "\n".join(out)

    met = [r for r in rows if r["met"] is True]
    missed = [r for r in rows if r["met"] is False]
    summary = (f"Targets met: {len(met)} of {len(met) + len(missed)}"
               + (" — missed: " + "; ".join(f"{r['no']} ({r['short']}: "
                                            + (r['lskit_text'] if r.get('exponent_target') else f"{r['ratio']:.2f}")
                                            + f" > {r['target']})" for r in missed) if missed else "") + ".")
    md = f"""# lskit benchmarks, side by side with vdb_tool and OpenVDB

Generated by `scripts/bench.py{' --quick' if opt['quick'] else ''}{' --thorough' if opt['thorough'] else ''}` on {when} in {elapsed / 60:.1f} min (mode **{CFG['mode']}**).
Median of {R} measured runs per side after {W} warm-up, the two commands alternated (A B, B A, …), unless a row says otherwise.
Times are wall time of the whole process (start to exit: read the scene, build, write the file) unless the task says
in-process; peak RSS is the child's ru_maxrss from wait4(). Ratio < 1: lskit is faster.

Machine: {MACHINE['nproc']} CPUs ({MACHINE.get('cpu', '?')}), {MACHINE.get('mem_gib', '?')} GiB RAM, Linux {MACHINE['kernel']};
{MACHINE['lskit_version']} (commit {MACHINE['git_commit']}), {MACHINE['vdb_tool_version']}, both on {', '.join(os.path.basename(l) for l in MACHINE['libopenvdb'])};
scratch files on {MACHINE['scratch_fs']}; load average {MACHINE['loadavg_start'][0]:.2f} at the start, {MACHINE['loadavg_end'][0]:.2f} at the end;
waited {MACHINE['waited_for_quiet_s']:.0f} s in all for other processes to go idle (the number runnable at each task's start is in results.json).

{table()}

{summary}

## Scaling (task 5): sphere r = 1, band ±3, end to end

{scaling_table()}

## Many primitives (task 6): where lskit's time goes

{many_section()}

## Notes

""" + "\n".join(f"- {n}" for n in notes) + f"""
- lskit writes through a temporary file that it fsyncs and renames into place (lib/src/vdb_io.cpp); vdb_tool writes
  the file directly. That is part of lskit's end-to-end times.
- lskit computes distances in double precision; OpenVDB's sphere computes them in float in index space, which leaves
  the low mantissa bits of its values zero, so its files compress better (see the file sizes above) and faster.
- vdb_tool's `-for` loop cannot draw random numbers (its `-eval` language has no random function), so task 6 feeds
  vdb_tool a `-config` file with one explicit `-sphere … ` + `-union rebuild=0` per sphere: the same spheres, written
  with the same 6 decimals, as the children of lskit's union node.
- Tasks 3 and 4 read the same .vdb of the sphere. Row 3 compares like with like: `lskit mesh --no-normals` writes
  positions and faces, as vdb_tool does (binary PLY both); row 3b is lskit's default, which adds per-vertex gradient
  normals (40 % more bytes). Row 4: `lskit analyze` writes the level set and the curvature grid, vdb_tool only its curvature grid.

## Commands

Scratch directory: `{TMP}`{' (kept)' if opt['keep'] or opt['tmp'] else ' (removed after the run)'}.

{commands_section()}
"""
    suffix = "-quick" if opt["quick"] else ("-only" if opt["only"] else "")
    with open(os.path.join(opt["out"], f"results{suffix}.md"), "w") as f: f.write(md)
    with open(os.path.join(opt["out"], f"results{suffix}.json"), "w") as f:
        json.dump({"generated": when, "elapsed_s": elapsed, "config": CFG, "options": opt, "machine": MACHINE,
                   "rows": rows, "summary": summary, "notes": notes, "raw": raw}, f, indent=1)
    print(md)
    log(f"wrote {os.path.join(opt['out'], f'results{suffix}.md')} and results{suffix}.json")
    # A full run also regenerates the summary in the README, between its bench:begin/end markers.
    readme = os.path.join(ROOT, "README.md")
    if not opt["quick"] and not opt["only"] and os.path.exists(readme):
        text = open(readme, encoding="utf-8").read()
        b, e = "<!-- bench:begin (generated by scripts/bench.sh) -->", "<!-- bench:end -->"
        if b in text and e in text:
            block = (f"{b}\nFrom `bash scripts/bench.sh` on {when} ({MACHINE['nproc']} CPUs, {MACHINE.get('mem_gib', '?')} GiB, "
                     f"load average {MACHINE['loadavg_start'][0]:.1f} at the start; commit {MACHINE['git_commit']}):\n\n"
                     f"{table()}\n\n{summary}\n{e}")
            text = text[:text.index(b)] + block + text[text.index(e) + len(e):]
            open(readme, "w", encoding="utf-8").write(text)
            log(f"updated the benchmark summary in {readme}")
    if not opt["keep"] and not opt["tmp"]:
        shutil.rmtree(TMP, ignore_errors=True)


if __name__ == "__main__":
    main()
