"""Where the wall time and the CPU of one paper sweep go (prints only; writes no section).

Runs ``nlsysid-run -m experiment=paper seed=0`` once into a fresh SQLite store,
sequentially or with ``--joblib`` (2 workers), and prints

* the phases: start-up (to the sweeper's first log line), the whole-sweep check (its
  own log line), up to the first run, the span of the runs and the sum of their
  durations (from the store), and the exit after the last run;
* the CPU: the machine's busy time over the run (``/proc/stat``; run it on an otherwise
  idle machine) and each process of the sweep (``/proc/<pid>/stat``, polled every
  0.25 s: the main process, the fork server, the workers);
* with ``--timeline``: every run's start and duration, in start order;
* with ``--burn``: a pure-Python loop alone and two at once, the machine's raw 2-core
  scaling;
* with ``--compose``: what one job's config costs in this process, on the paper grid:
  Hydra's composition (``load_sweep_config``, what a launcher does per job) against the
  pickle round trip of the sweeper's snapshot (what it does instead), best of 3 passes.

    python -m bench.sweep_profile            # sequential
    python -m bench.sweep_profile --joblib   # joblib launcher, 2 workers
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.bench_sweep import JOBLIB, command
from bench.harness import machine

TICK = os.sysconf("SC_CLK_TCK")
LOG_TIME = re.compile(r"^\[(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3})\]")


def busy() -> float:
    """Busy CPU seconds of the whole machine so far (user, nice, system, irq)."""
    f = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    return (f[0] + f[1] + f[2] + f[5] + f[6]) / TICK


def descendants(root: int) -> dict[int, tuple[int, float, str]]:
    """``{pid: (ppid, user + system CPU s, command)}`` of ``root`` and its descendants."""
    procs = {}
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            cmd = Path(f"/proc/{pid}/cmdline").read_text().replace("\0", " ")
        except OSError:
            continue
        procs[int(pid)] = (int(stat[1]), (int(stat[11]) + int(stat[12])) / TICK, cmd)
    out, todo = {}, [root]
    while todo:
        p = todo.pop()
        if p in procs:
            out[p] = procs[p]
            todo += [c for c, v in procs.items() if v[0] == p]
    return out


def log_time(line: str) -> float | None:
    m = LOG_TIME.match(line)
    if m is None:
        return None
    return dt.datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S,%f").timestamp()


def burn(n: int = 20_000_000) -> None:
    code = f"s=0\nfor i in range({n}): s+=i*i"
    cmd = [sys.executable, "-c", code]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    alone = time.perf_counter() - t0
    t0 = time.perf_counter()
    procs = [subprocess.Popen(cmd) for _ in range(2)]
    for p in procs:
        p.wait()
    both = time.perf_counter() - t0
    print(f"raw scaling: one loop alone {alone:.2f} s, two at once {both:.2f} s")


def compose_cost(passes: int = 3) -> None:
    """Per job of the paper grid: Hydra's composition against the snapshot round trip."""
    import pickle

    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from hydra_plugins.nlsysid_sweeper.nlsysid_sweeper import order_jobs
    from nlsysid.callbacks import sweep_jobs
    from nlsysid.config import conf_dir

    with initialize_config_dir(version_base="1.3", config_dir=str(conf_dir())):
        master = compose(
            "config", overrides=["experiment=paper", "seed=0"], return_hydra_config=True
        )
        loader = GlobalHydra.instance().config_loader()
        jobs = order_jobs(sweep_jobs(master) or [], None)
        best_compose = best_trip = float("inf")
        for _ in range(passes):
            t0 = time.perf_counter()
            configs = [loader.load_sweep_config(master, list(j)) for j in jobs]
            best_compose = min(best_compose, time.perf_counter() - t0)
            t0 = time.perf_counter()
            for cfg in configs:
                pickle.loads(pickle.dumps(cfg, protocol=pickle.HIGHEST_PROTOCOL))
            best_trip = min(best_trip, time.perf_counter() - t0)
    n = len(jobs)
    print(
        f"paper grid, {n} jobs: composing {best_compose / n * 1e3:.1f} ms a job, "
        f"snapshot pickle + unpickle {best_trip / n * 1e3:.2f} ms a job "
        f"({best_compose / best_trip:.0f}x); best of {passes} passes"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--joblib", action="store_true", help="joblib launcher, 2 workers")
    ap.add_argument("--burn", action="store_true", help="also the raw 2-core scaling")
    ap.add_argument(
        "--timeline", action="store_true", help="also every run's start and duration"
    )
    ap.add_argument(
        "--compose",
        action="store_true",
        help="only the per-job cost of composing against the sweeper's snapshot",
    )
    args = ap.parse_args()
    print(machine())
    if args.compose:
        compose_cost()
        return
    if args.burn:
        burn()
    with tempfile.TemporaryDirectory() as tmp:
        logs = Path(tmp) / "logs"
        cmd = command(logs, JOBLIB if args.joblib else [], quick=False)
        cpu0, t0 = busy(), time.time()
        proc = subprocess.Popen(
            cmd, cwd=tmp, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        seen: dict[int, tuple[int, float, str]] = {}
        while proc.poll() is None:
            seen.update(descendants(proc.pid))
            time.sleep(0.25)
        t_end, cpu1 = time.time(), busy()
        out = proc.stdout.read() if proc.stdout else ""
        if proc.returncode != 0:
            sys.exit(f"{' '.join(cmd)} failed:\n{out[-3000:]}")
        from mlflow.tracking import MlflowClient

        client = MlflowClient(f"sqlite:///{logs / 'mlflow.db'}")
        exp = client.get_experiment_by_name("paper")
        runs = client.search_runs([exp.experiment_id], max_results=1000)
    first = min(r.info.start_time for r in runs) / 1000
    last = max(r.info.end_time for r in runs) / 1000
    in_runs = sum(r.info.end_time - r.info.start_time for r in runs) / 1000
    stamps = [s for s in map(log_time, out.splitlines()) if s is not None]
    check = re.search(r"checked the configs of \d+ jobs in ([\d.]+) s", out)
    wall = t_end - t0
    mode = "joblib(2)" if args.joblib else "sequential"
    print(f"{mode}: {len(runs)} runs, wall {wall:.1f} s")
    print(f"  start-up (to the sweeper's first log line) {stamps[0] - t0:.1f} s")
    print(f"  check {check.group(1) if check else '?'} s (its log line)")
    print(f"  up to the first run {first - t0:.1f} s")
    print(f"  runs: span {last - first:.1f} s, sum of durations {in_runs:.1f} s")
    print(f"  after the last run {t_end - last:.1f} s")
    print(
        f"  machine busy CPU {cpu1 - cpu0:.1f} core-s ({(cpu1 - cpu0) / wall:.2f} cores)"
    )
    for pid, (ppid, cpu, cmdline) in sorted(seen.items()):
        role = (
            "main"
            if pid == proc.pid
            else "fork server"
            if "forkserver" in cmdline and ppid == proc.pid
            else "worker"
            if "forkserver" in cmdline
            else "helper"
        )
        print(f"  pid {pid} ({role}): {cpu:.1f} CPU s")
    if args.timeline:
        print("  runs in start order (start after the command, duration, name):")
        for r in sorted(runs, key=lambda r: r.info.start_time):
            start = r.info.start_time / 1000 - t0
            took = (r.info.end_time - r.info.start_time) / 1000
            print(f"    {start:6.1f} s  {took:5.1f} s  {r.info.run_name}")


if __name__ == "__main__":
    main()
