"""Interleaved fresh-process wall times (measured from outside: spawn to exit) of the start-up cases.
usage: python bench.py ROUNDS. Prints per-case median, min, max and the per-round table; writes bench.json."""
import json, os, resource, statistics, subprocess, sys, time
PY = "/work/main/.venv/bin/python"
WT = "/work/wt/merge12"
HERE = os.path.dirname(os.path.abspath(__file__))
env = dict(os.environ, PYTHONPATH=WT)
FLOOR = HERE + "/floor/floor_cli.py"
RUN = ["run", "vhb_sine", "--no-plots", "--out"]
cases = {
    "python -c pass": [PY, "-c", "pass"],
    "import numpy": [PY, "-c", "import numpy"],
    "demo MCJIT from numba's cached objects: numpy + llvmlite + load + IDA solve": [PY, HERE + "/demo.py", "--loader", "mcjit_multi"],
    "floor first run, .so: import dynsim + Simulation(vhb_sine).run()": [PY, FLOOR, "--first-run", "vhb_sine"],
    "floor first run, MCJIT": [PY, FLOOR, "--mcjit", "--first-run", "vhb_sine"],
    "floor CLI, .so": [PY, FLOOR, *RUN, HERE + "/o_f1"],
    "floor CLI, MCJIT": [PY, FLOOR, "--mcjit", *RUN, HERE + "/o_f2"],
    "first run today: import dynsim + Simulation(vhb_sine).run()": [PY, "-c", "import dynsim; from dynsim import builtin; from dynsim.simulation import Simulation; Simulation(builtin.load('vhb_sine')).run()"],
    "dynsim run vhb_sine --no-plots (today)": [PY, "-m", "dynsim.cli", *RUN, HERE + "/o"],
}
rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 7
times = {k: [] for k in cases}
cpu = {k: [] for k in cases}
for k, cmd in cases.items():  # one warm-up round (page cache, numba cache)
    subprocess.run(cmd, cwd=WT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
for r in range(rounds):
    for k, cmd in cases.items():
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        p = subprocess.run(cmd, cwd=WT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        dt = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu[k].append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
        if p.returncode != 0 or ("demo" in k and "ok=True" not in p.stdout):
            sys.exit(f"{k} failed: {p.stdout}\n{p.stderr}")
        times[k].append(dt)
    print(f"round {r + 1}: load {os.getloadavg()[0]:.2f}", flush=True)
res = {k: dict(median=statistics.median(v), min=min(v), max=max(v), all=v, cpu_median=statistics.median(cpu[k]),
              cpu_all=cpu[k]) for k, v in times.items()}
json.dump(res, open(HERE + f"/bench-{time.strftime('%H%M')}.json", "w"), indent=1)
w = max(map(len, cases))
for k, v in res.items():
    print(f"{k:<{w}}  wall median {v['median']:.3f}  min {v['min']:.3f}  max {v['max']:.3f}  | CPU median {v['cpu_median']:.3f}")
