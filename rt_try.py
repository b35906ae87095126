import sys, time, logging, json
from pathlib import Path
def main():
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    from controller.data.builtin import load_profile, load_bench
    from controller.hw.sim_backend import SimBackend
    from controller.rt.engine import RunEngine
    from tests.controller.rt.conftest import part_of
    pace = sys.argv[1]; secs = float(sys.argv[2]); bench = sys.argv[3] if len(sys.argv) > 3 else "paper"
    out = Path(f"/tmp/run-{pace}"); import shutil; shutil.rmtree(out, ignore_errors=True)
    t = time.perf_counter()
    e = RunEngine(SimBackend(pace=pace), load_profile("30t"), load_bench(bench), part_of("slopes", secs), out, pace=pace)
    o = e.run()
    print(o.label, o.detail, o.samples, o.cycle_samples, o.safe_state, "wall", time.perf_counter()-t, "startup", e.startup_s)
    print(json.dumps(o.summary["mu"]["filtered"]), json.dumps(o.summary["loop_stats"], indent=0))
if __name__ == "__main__":
    main()
