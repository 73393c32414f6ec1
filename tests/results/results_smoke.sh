#!/usr/bin/env bash
# CI smoke run of the results pipeline (tools/results/run.sh --scale smoke): so that the
# documented small and GPU scales cannot silently break. Checks what must hold whatever the
# (barely trained) numbers: every trained row trained its steps (every stage), every row was
# evaluated on every test pair of both worlds, the tables' RMS errors, inliers and success
# rates equal an independent recomputation from the per-pair outcomes, the pictures exist.
#   results_smoke.sh <repo root> <bin dir>
set -euo pipefail
root="$1"; bin="$2"
dir="$(mktemp -d /tmp/noctua-results-smoke.XXXXXX)"
trap 'rm -rf "$dir"' EXIT
NOCTUA_BIN="$bin" bash "$root/tools/results/run.sh" --scale smoke --jobs 2 --out "$dir/r" > "$dir/out.log" 2>&1 || {
  cat "$dir/out.log"; tail -n 20 "$dir"/r/logs/*.log; exit 1; }
tail -n 5 "$dir/out.log"
/usr/bin/python3 - "$dir/r" <<'PY'
import json, math, os, sys
r = sys.argv[1]
learned = ["featnet", "transnet", "transnet-after-featnet", "joint", "transnet-surf",
           "sumlog", "sumlog-e", "mlp-e"]
methods = learned + ["surf", "sift", "orb"]
want_pairs = {"A": 8, "B": 4}
for m in learned:
    steps = [json.loads(l) for l in open(os.path.join(r, "train", m, "train_log.jsonl"))
             if '"validation"' not in l]
    stages = sorted({s["stage"] for s in steps})
    # transnet-after-featnet takes its FeatNet stage from the featnet row: only stage 2 runs.
    assert stages == ([1] if m == "transnet-after-featnet" else [0]), (m, stages)
    assert len(steps) == 2 and all(math.isfinite(s["total"]) for s in steps), (m, steps)
    assert os.path.exists(os.path.join(r, "train", m, m + ".ckpt")), m
for w, n in want_pairs.items():
    for m in methods:
        e = json.load(open(os.path.join(r, "eval", f"{w}-{m}.json")))[0]
        pairs = e["pairs"]
        assert e["method"] == m and len(pairs) == n == e["overall"]["pairs"], (w, m, len(pairs))
        loc = [p for p in pairs if p["localized"]]
        o = e["overall"]
        assert o["localized"] == len(loc) and o["failed"] == n - len(loc), (w, m, o)
        if loc:
            rms = lambda k: math.sqrt(sum(p[k] ** 2 for p in loc) / len(loc))
            for k in ("dx_m", "dy_m", "dtheta_deg"):
                assert abs(o["rms_" + k] - rms(k)) <= 1e-9 * (1 + rms(k)), (w, m, k, o, rms(k))
        inl = sum(p["inliers"] for p in pairs) / n
        ok = sum(1 for p in loc if math.hypot(p["dx_m"], p["dy_m"]) <= 0.25 and
                 abs(p["dtheta_deg"]) <= 2.0) / n
        assert abs(o["mean_inliers"] - inl) < 1e-9 and abs(o["success_rate"] - ok) < 1e-9, (w, m, o)
        by = e.get("by_darkness", {})
        assert sum(v["pairs"] for v in by.values()) == n, (w, m, by)
report = open(os.path.join(r, "report.md")).read()
for row in ["TransNet <- FeatNet", "TransNet + FeatNet", "SumLog-E", "MLP-E", "SURF", "SIFT (extra)"]:
    assert ("| " + row + " |") in report, row
# The zero-motion row closes each world's overall table: never a failure, never inliers.
zero = [l for l in report.splitlines() if l.startswith("| Zero motion (identity pose) |")]
assert len(zero) >= 2 and all(l.split("|")[8].strip() == "-" and l.split("|")[10].strip() == "0"
                              for l in zero), zero
for p in ["cdf-A.png", "cdf-B.png", "loss-curves.png", "summary.json"]:
    assert os.path.getsize(os.path.join(r, p)) > 1000, p
figs = [f for f in os.listdir(os.path.join(r, "figures")) if f.endswith(".png")]
assert any(f.startswith("figure4-joint-A-") for f in figs), figs
print("results smoke: ok,", len(methods), "methods x 2 worlds,", len(figs), "figures")
PY
