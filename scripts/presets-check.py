#!/usr/bin/env python3
"""The honeybee presets and Radiance's defaults (crates/cli/tests/presets_vs_radiance.rs) for any
renderer command, e.g. candela's GPU on the device machine, where the cli test binary cannot run:

  scripts/presets-check.py CORPUS/CASE PRESET --bin "candela rtrace" --opts "-g+" [--runs 3]

Radiance 6 `rtrace -n 1` (from PATH, on an octree made here) runs --runs times with new seeds
(each started in a clock second of its own: Radiance 6.0a seeds from time(0)); BIN runs once on
the .rad files; judged by radcheck's rtrace criterion against the runs' per-sensor mean and sd
(shared/tools/radcheck.py, imported from RADCHECK or beside the corpus). A last Radiance run
with a new seed, judged the same way, says whether the criterion holds for Radiance itself;
with --rn N, so does one Radiance -n N run (N processes, a cache each, filled in another order:
the peer of a parallel cache such as the GPU's). Prints one line per renderer; exit 0 when BIN
passes or fails only where one of those Radiance runs fails too ("FAIL as Radiance")."""
import argparse, importlib.util, math, os, shlex, statistics, subprocess, sys, time

PRESETS = {
    "defaults": "-ab 2",
    "low": "-ab 2 -ad 512 -as 128 -ar 16 -aa .25 -dj 0 -ds .5 -dt .5 -dc .25 -dr 0 -dp 64 -st .85 -lr 4 -lw .05 -ss 0",
    "medium": "-ab 3 -ad 2048 -as 2048 -ar 64 -aa .2 -dj .5 -ds .25 -dt .25 -dc .5 -dr 1 -dp 256 -st .5 -lr 6 -lw .01 -ss .7",
    "high": "-ab 6 -ad 4096 -as 4096 -ar 128 -aa .1 -dj 1 -ds .05 -dt .15 -dc .75 -dr 3 -dp 512 -st .15 -lr 8 -lw .005 -ss 1",
}


def radcheck_module(case_dir):
    path = os.environ.get("RADCHECK") or os.path.join(os.path.dirname(os.path.abspath(case_dir)), "..", "tools", "radcheck.py")
    spec = importlib.util.spec_from_file_location("radcheck", path)
    m = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(m)
    return m


def judge(rc, ours, runs):
    """radcheck's criterion (cmd_rtrace) with the reference from `runs` (lists of Y per sensor)."""
    n = len(runs)
    ref = [(statistics.mean(v), statistics.stdev(v)) for v in zip(*runs)]
    means = [m for m, _ in ref]
    scale = sorted(abs(m) for m in means)[len(means) // 2] or 1.0
    floor = 1e-3 * scale
    k = math.sqrt(1.0 + 1.0 / n)
    rel_rad = math.sqrt(sum((s / max(abs(m), floor)) ** 2 for m, s in ref) / len(ref))
    rel_ours = math.sqrt(sum(((o - m) / max(abs(m), floor)) ** 2 for o, (m, _) in zip(ours, ref)) / len(ref))
    bias = sum(ours) / sum(means) - 1.0
    bias_lim = 0.01 + 3.0 * rel_rad * k / math.sqrt(len(ref))
    noise_lim = 1.5 * rel_rad * k + 0.005
    outliers = sum(1 for o, (m, _) in zip(ours, ref) if abs(o - m) > (5.0 * rel_rad * k + 0.005) * max(abs(m), floor))
    ok = abs(bias) <= bias_lim and rel_ours <= noise_lim and outliers <= 0.01 * len(ref)
    return ok, f"bias={bias:+.2%} (limit {bias_lim:.2%}) scatter={rel_ours:.2%} vs radiance {rel_rad:.2%} (limit {noise_lim:.2%}) outliers={outliers}"


def main():
    p = argparse.ArgumentParser()
    p.add_argument("case")
    p.add_argument("preset", choices=PRESETS)
    p.add_argument("--bin", required=True)
    p.add_argument("--opts", default="")
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--rn", type=int, default=0,
                   help="also judge one Radiance run with -n RN (processes with a cache each: a parallel "
                        "renderer's peer); BIN then fails only where that run passes")
    a = p.parse_args()
    rc = radcheck_module(a.case)
    case = rc.load_case(a.case)
    name = case.get("name", os.path.basename(a.case.rstrip("/")))
    env = rc.case_env(a.case)
    opts = shlex.split(PRESETS[a.preset]) + shlex.split(case["params"].get("extra", ""))
    sensors = os.path.join(a.case, case["sensors"]["irradiance"])
    oct_args, tmp = rc.scene_args(case, a.case, "oct")

    def run(cmd):
        t0 = time.monotonic()
        with open(sensors, "rb") as inp:
            r = subprocess.run(cmd, cwd=a.case, env=env, stdin=inp, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        if r.returncode != 0:
            sys.stderr.write(r.stderr.decode(errors="replace")[-1500:])
            raise SystemExit(f"{name} {a.preset}: could not run: {' '.join(cmd)}")
        return [rc.lum(v) for v in rc.parse_rgb(r.stdout.decode(errors="replace"))], time.monotonic() - t0

    runs, rwall = [], 0.0
    for _ in range(a.runs + 1):
        time.sleep(1.0 - time.time() % 1.0 + 0.05)   # a clock second (seed) of its own
        v, w = run(["rtrace", "-h", "-I", "-ov", "-n", "1"] + opts + oct_args)
        runs.append(v)
        rwall += w
    fresh = runs.pop()
    if any(runs[i] == runs[j] for i in range(len(runs)) for j in range(i)):
        raise SystemExit(f"{name} {a.preset}: two Radiance runs repeat each other (seeding)")
    ours, wall = run(shlex.split(a.bin) + ["-h", "-I", "-ov"] + opts + shlex.split(a.opts) + rc.scene_args(case, a.case, "rad")[0])
    ok_r, text_r = judge(rc, fresh, runs)
    ok, text = judge(rc, ours, runs)
    print(f"{name} {a.preset} Radiance new seed: {'PASS' if ok_r else 'FAIL'}: {text_r} wall={rwall / (a.runs + 1):.2f}s")
    peer_fails = not ok_r
    if a.rn > 1:
        vn, wn = run(["rtrace", "-h", "-I", "-ov", "-n", str(a.rn)] + opts + oct_args)
        ok_n, text_n = judge(rc, vn, runs)
        print(f"{name} {a.preset} Radiance -n {a.rn}: {'PASS' if ok_n else 'FAIL'}: {text_n} wall={wn:.2f}s")
        peer_fails = peer_fails or not ok_n
    if tmp:
        os.unlink(tmp)
    verdict = "PASS" if ok else "FAIL as Radiance" if peer_fails else "FAIL"
    print(f"{name} {a.preset} {a.bin} {a.opts}: {verdict}: {text} wall={wall:.2f}s")
    return 0 if ok or peer_fails else 1


if __name__ == "__main__":
    sys.exit(main())
