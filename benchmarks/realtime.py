"""Real-time timing of ``flexarm run`` on the virtual arm over loopback (issue 26).

Starts ``flexarm virtual-arm`` and ``flexarm run`` as two processes (each asking for
``SCHED_FIFO`` and its own core), runs the controller at 3 ms for ``--duration`` (60 s)
and reports the runner's record: samples, late samples (start > T/2 after the deadline),
missed samples, sample-start jitter (|start − deadline|) p50/p99/max, compute time
(``step()``) p99 and the latency from sample to command p99 — with the load average of
the machine before and after, since the timing is only as good as the machine is idle.
Targets on an idle 2-core machine: jitter p99 ≤ 1 ms, no late sample, compute p99 ≤
0.1 ms. A figure of the jitter and compute time per sample goes to ``--plot``.

    .venv/bin/python benchmarks/realtime.py [--duration 60s] [--controller nominal]
        [--out DIR] [--plot realtime.png]

The two-mass adaptive controller (``--controller adaptive``) also shows the retuning at
the estimate's release: ``service()`` (python-control and the plan) runs inside the
sample that released it, tens of milliseconds, so the samples queued meanwhile start
late (they are then processed at once) and the arm's watchdog holds 0 A.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _flexarm(*args: str, **kwargs) -> subprocess.Popen:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-m", "flexarm", *args], env=env, text=True,
                            **kwargs)


def _cpu_busy() -> tuple[float, float]:
    """(busy, total) jiffies of all CPUs since boot (/proc/stat)."""
    with open("/proc/stat") as handle:
        fields = [float(v) for v in handle.readline().split()[1:]]
    idle = fields[3] + fields[4]
    return sum(fields) - idle, sum(fields)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", default="60s")
    parser.add_argument("--controller", default="nominal")
    parser.add_argument("--arm", default="two-mass")
    parser.add_argument("--out", default=None, help="folder for the logs and records")
    parser.add_argument("--plot", default=None, help="figure of jitter and compute time")
    args = parser.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="realtime-"))
    out.mkdir(parents=True, exist_ok=True)
    load_before = os.getloadavg()
    arm = _flexarm("virtual-arm", args.arm, "--port", "0", "--sessions", "1", "--json",
                   str(out / "arm.json"), stdout=subprocess.PIPE)
    url = arm.stdout.readline().split()[-1]
    busy0, total0 = _cpu_busy()
    started = time.monotonic()
    run = _flexarm("run", args.arm, "--arm", url, "--controller", args.controller, "--duration",
                   args.duration, "--json", str(out / "run.json"), "--log", str(out / "run.csv"),
                   stdout=subprocess.PIPE)
    output, _ = run.communicate()
    elapsed = time.monotonic() - started
    busy1, total1 = _cpu_busy()
    arm.wait(timeout=60)
    record = json.loads((out / "run.json").read_text())
    load_after = os.getloadavg()
    ms = lambda v: "-" if v is None else f"{v * 1e3:.3f} ms"  # noqa: E731
    print(f"flexarm run {args.arm} --controller {args.controller} --duration {args.duration} "
          f"on the virtual arm (loopback), {os.cpu_count()} CPUs")
    print(f"real time          {record['real_time']}")
    busy = 100 * (busy1 - busy0) / (total1 - total0)
    print(f"load average       {load_before[0]:.2f} before, {load_after[0]:.2f} after (1 min); "
          f"CPUs {busy:.0f} % busy during the run (this run included)")
    print(f"samples            {record['samples']} of {record['planned_samples']} "
          f"({elapsed:.1f} s wall, the start included)")
    print(f"late samples       {record['late_samples']} (start > T/2 after the deadline)")
    print(f"missed samples     {record['missed_samples']}; late datagrams "
          f"{record['late_datagrams']}; link dropped {record['link']['dropped_total']}")
    for name in ("jitter_s", "compute_s", "latency_s"):
        summary = record[name]
        print(f"{name[:-2]:18s} p50 {ms(summary['p50'])}, p99 {ms(summary['p99'])}, "
              f"max {ms(summary['max'])}")
    events = [e for e in record["events"] if e[1] != "bad-sample"]
    for t, kind, detail in events:
        print(f"event              t = {t:.3f} s {kind}: {detail}")
    if args.plot:
        import pandas as pd
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        log = pd.read_csv(out / "run.csv")
        period = record["period_s"]
        jitter = (log["wall_time_s"] - log["t_s"]).to_numpy()
        fig = Figure(figsize=(10, 6))
        FigureCanvasAgg(fig)
        top, bottom = fig.subplots(2, 1, sharex=True)
        top.plot(log["t_s"], jitter * 1e3, lw=0.6, color="tab:blue",
                 label="sample start − k·T (drift of the arm's clock included)")
        top.axhline(period / 2 * 1e3, color="tab:red", ls="--", lw=1,
                    label="late beyond T/2 of its deadline (deadlines follow the arm)")
        top.set_ylabel("start − k·T [ms]")
        top.legend(loc="upper right", fontsize=8)
        bottom.semilogy(log["t_s"], np.maximum(log["latency_s"], 1e-6) * 1e3, lw=0.6,
                        color="tab:green", label="latency: sample in hand → command sent")
        bottom.set_ylabel("latency [ms]")
        bottom.set_xlabel("t = k·T [s]")
        bottom.legend(loc="upper right", fontsize=8)
        for ax in (top, bottom):
            ax.grid(True, alpha=0.3)
        fig.suptitle(f"flexarm run {args.arm} --controller {args.controller} on the virtual arm: "
                     f"jitter p99 {ms(record['jitter_s']['p99'])}, late "
                     f"{record['late_samples']}; CPUs {busy:.0f} % busy (load "
                     f"{load_before[0]:.2f})", fontsize=10)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f"wrote {args.plot}")
    return 0 if run.returncode == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
