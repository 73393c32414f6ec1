#!/usr/bin/env python3
"""Tables and pictures of a tools/results/run.sh run (docs/results.md).

Reads RESULTS/eval/<world>-<method>.json (noctua eval --json) and
RESULTS/train/<method>/train_log.jsonl; writes into RESULTS:
  report.md         the Table 1 columns per world, overall and by darkness, plus the
                    training summary (steps, last losses, wall time per method)
  summary.json      the same numbers without the per-pair outcomes
  cdf-<world>.png   error distributions: fraction of pairs within a translation / yaw error
                    (failures never count as within), one curve per method
  loss-curves.png   the training loss of every trained method, per stage (moving average)
  validation-curves.png  validation success and median |dx| of every trained method against
                    optimiser step and seconds (where its log holds validations)
Each world's tables end with the zero-motion row (the identity pose for every evaluated pair,
tools/results/identity_baseline.py) where RESULTS/world-<world> holds the manifest and
calibration: a learned row that is not far above it has not learned to localize.
Pictures need matplotlib; without it the tables are still written (and that is said).
"""
import argparse
import json
import math
import os
import statistics
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from identity_baseline import test_motions  # noqa: E402

ORDER = ["transnet", "featnet", "transnet-after-featnet", "joint", "surf", "transnet-surf",
         "sumlog", "sumlog-e", "mlp-e", "sift", "orb", "xfeat", "xfeat-lighterglue", "disk-lightglue",
         "aliked-lightglue"]
ROW = {"transnet": "TransNet", "featnet": "FeatNet",
       "transnet-after-featnet": "TransNet <- FeatNet", "joint": "TransNet + FeatNet",
       "surf": "SURF", "transnet-surf": "TransNet + SURF", "sumlog": "SumLog",
       "sumlog-e": "SumLog-E", "mlp-e": "MLP-E", "sift": "SIFT (extra)", "orb": "ORB (extra)",
       "xfeat": "XFeat, pretrained (extra)",
       "xfeat-lighterglue": "XFeat + LighterGlue, pretrained (extra)",
       "disk-lightglue": "DISK + LightGlue, pretrained (extra)",
       "aliked-lightglue": "ALIKED + LightGlue, pretrained (extra)"}
DARKNESS = ["day", "dusk", "night", "deep night"]
WORLDS = {"A": "world A (held-out runs of the training world)",
          "B": "world B (never trained on: generalization)"}
SUCCESS = "within 0.25 m and 2 deg"
ZERO_MOTION = "Zero motion (identity pose)"


def load_evals(results):
    evals = {}
    for world in WORLDS:
        for m in ORDER:
            path = os.path.join(results, "eval", f"{world}-{m}.json")
            if not os.path.exists(path):
                continue
            with open(path) as f:
                data = json.load(f)
            if not isinstance(data, list) or len(data) != 1:
                raise ValueError(f"{path}: expected one method's evaluation")
            evals[(world, m)] = data[0]
    return evals


def load_train_log(results, method):
    path = os.path.join(results, "train", method, "train_log.jsonl")
    steps, validations = [], []
    if not os.path.exists(path):
        return None
    records = []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                continue  # a line cut short by an interrupted run
    continue_seconds(records)
    for rec in records:
        (validations if "validation" in rec else steps).append(rec)
    return {"steps": steps, "validations": validations}


def continue_seconds(records):
    """A training resumed from its checkpoint (tools/gpu/results-prebuilt.sh EXTEND, or a run
    picked up after a deadline) logs its seconds from 0 again; the curves want the seconds
    its stage has trained in all (a new stage starts at 0). `records` is one log's records in
    file order; adjusted in place."""
    offset, last = {}, {}
    for rec in records:
        if "seconds" not in rec:
            continue
        stage = rec.get("stage", 0)
        if rec["seconds"] + offset.get(stage, 0.0) < last.get(stage, 0.0):
            offset[stage] = last[stage]
        rec["seconds"] += offset.get(stage, 0.0)
        last[stage] = rec["seconds"]


def zero_motion(results, evals):
    """{world: {"overall": summary, "by_darkness": {d: summary}}} of the identity estimate over
    the pairs the methods were evaluated on (ids and darkness from one evaluation), in the
    summary keys of noctua eval; worlds whose manifest is not under RESULTS are left out."""
    out = {}
    for world in WORLDS:
        ev = next((e for (w, _), e in sorted(evals.items()) if w == world), None)
        wdir = os.path.join(results, f"world-{world}")
        if ev is None or not os.path.exists(os.path.join(wdir, "manifest.txt")):
            continue
        motions = test_motions(wdir)
        groups = {}
        for p in ev["pairs"]:
            if p["sample_id"] not in motions:
                raise ValueError(f"{wdir}: evaluated pair {p['sample_id']} is not a test pair")
            m = motions[p["sample_id"]]
            groups.setdefault("overall", []).append(m)
            groups.setdefault(p["darkness"], []).append(m)

        def summary(ms):
            rms = lambda i: math.sqrt(sum(m[i] ** 2 for m in ms) / len(ms))
            med = lambda i: statistics.median(abs(m[i]) for m in ms)
            ok = sum(1 for x, y, yaw in ms if math.hypot(x, y) <= 0.25 and abs(yaw) <= 2.0)
            return {"pairs": len(ms), "localized": len(ms), "failed": 0, "mean_inliers": None,
                    "rms_dx_m": rms(0), "median_abs_dx_m": med(0), "rms_dy_m": rms(1),
                    "median_abs_dy_m": med(1), "rms_dtheta_deg": rms(2),
                    "median_abs_dtheta_deg": med(2), "success_rate": ok / len(ms)}
        out[world] = {"overall": summary(groups.pop("overall")),
                      "by_darkness": {d: summary(ms) for d, ms in groups.items()}}
    return out


def fmt(v, digits):
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"


def row_cells(summary):
    if summary is None or summary.get("pairs", 0) == 0:
        return None
    loc = summary["localized"] > 0

    def err(key, digits):  # RMS and median |.| over the localized pairs; "-" when none was
        return fmt(summary.get(key) if loc else None, digits)
    return [err("rms_dx_m", 3), err("median_abs_dx_m", 3), err("rms_dy_m", 3),
            err("median_abs_dy_m", 3), err("rms_dtheta_deg", 2), err("median_abs_dtheta_deg", 2),
            fmt(summary["mean_inliers"], 1), f"{100 * summary['success_rate']:.1f}%",
            str(summary["failed"]), str(summary["pairs"])]


HEADER = ("| method | dx (m) | med dx | dy (m) | med dy | dθ (deg) | med dθ | inliers | success "
          "| failed | pairs |\n"
          "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n")


def tables(evals, zero=None):
    zero = zero or {}
    text = []
    for world, title in WORLDS.items():
        present = [m for m in ORDER if (world, m) in evals]
        if not present:
            continue
        text.append(f"### {title}: overall\n\n" + HEADER)
        for m in present:
            cells = row_cells(evals[(world, m)]["overall"])
            if cells:
                text.append(f"| {ROW[m]} | " + " | ".join(cells) + " |\n")
        if world in zero:
            text.append(f"| {ZERO_MOTION} | " + " | ".join(row_cells(zero[world]["overall"])) + " |\n")
        text.append("\n")
        for d in DARKNESS:
            rows = []
            for m in present:
                cells = row_cells(evals[(world, m)].get("by_darkness", {}).get(d))
                if cells:
                    rows.append(f"| {ROW[m]} | " + " | ".join(cells) + " |\n")
            z = zero.get(world, {}).get("by_darkness", {}).get(d)
            if rows and z:
                rows.append(f"| {ZERO_MOTION} | " + " | ".join(row_cells(z)) + " |\n")
            if rows:
                text.append(f"### {title}: {d}\n\n" + HEADER + "".join(rows) + "\n")
    return "".join(text)


def training_table(results):
    lines = ["| method | stage | steps | first loss | last loss (mean of last 10%) | usable pairs/step |\n",
             "|---|---:|---:|---:|---:|---:|\n"]
    logs = {}
    for m in ORDER:
        log = load_train_log(results, m)
        if not log or not log["steps"]:
            continue
        logs[m] = log
        for stage in sorted({r["stage"] for r in log["steps"]}):
            recs = [r for r in log["steps"] if r["stage"] == stage]
            tail = recs[-max(1, len(recs) // 10):]
            mean_tail = sum(r["total"] for r in tail) / len(tail)
            usable = sum(r.get("usable_pairs", 0) for r in recs) / len(recs)
            lines.append(f"| {ROW[m]} | {stage + 1} | {recs[-1]['step']} | {recs[0]['total']:.4g} | "
                         f"{mean_tail:.4g} | {usable:.2f} |\n")
    return "".join(lines) if len(lines) > 2 else "", logs


def cdf_pictures(results, evals, plt):
    written = []
    for world, title in WORLDS.items():
        present = [m for m in ORDER if (world, m) in evals]
        if not present:
            continue
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
        for m in present:
            pairs = evals[(world, m)]["pairs"]
            n = len(pairs)
            if n == 0:
                continue
            trans = sorted(math.hypot(p["dx_m"], p["dy_m"]) for p in pairs if p["localized"])
            yaw = sorted(abs(p["dtheta_deg"]) for p in pairs if p["localized"])
            style = "--" if m in ("surf", "sift", "orb", "xfeat", "xfeat-lighterglue",
                                  "disk-lightglue", "aliked-lightglue",
                                  "transnet-surf") else "-"
            for ax, vals in ((axes[0], trans), (axes[1], yaw)):
                xs = [0.0] + vals
                ys = [0.0] + [(i + 1) / n for i in range(len(vals))]
                ax.step(xs, ys, where="post", linestyle=style, label=ROW[m])
        axes[0].set_xscale("symlog", linthresh=0.05)
        axes[0].set_xlim(0, 20)
        axes[0].axvline(0.25, color="grey", linewidth=0.8)
        axes[0].set_xlabel("planar translation error sqrt(dx² + dy²) (m)")
        axes[1].set_xscale("symlog", linthresh=0.5)
        axes[1].set_xlim(0, 90)
        axes[1].axvline(2.0, color="grey", linewidth=0.8)
        axes[1].set_xlabel("yaw error |dθ| (deg)")
        for ax in axes:
            ax.set_ylim(0, 1)
            ax.set_ylabel("fraction of test pairs (failures never count)")
            ax.grid(alpha=0.3)
        axes[1].legend(fontsize=7, loc="lower right")
        fig.suptitle(f"Error distributions, {title}")
        fig.tight_layout()
        path = os.path.join(results, f"cdf-{world}.png")
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def loss_picture(results, logs, plt):
    if not logs:
        return []
    names = [m for m in ORDER if m in logs]
    cols = 3
    rows = (len(names) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, m in zip([a for r in axes for a in r], names):
        recs = logs[m]["steps"]
        for stage in sorted({r["stage"] for r in recs}):
            s = [r for r in recs if r["stage"] == stage]
            k = max(1, len(s) // 25)
            xs = [r["step"] for r in s]
            ys = [r["total"] for r in s]
            smooth = [sum(ys[max(0, i - k + 1):i + 1]) / len(ys[max(0, i - k + 1):i + 1])
                      for i in range(len(ys))]
            ax.plot(xs, ys, alpha=0.25, linewidth=0.7)
            ax.plot(xs, smooth, label=f"stage {stage + 1} total (mean of {k})")
        ax.set_title(ROW[m], fontsize=9)
        ax.set_xlabel("optimiser step")
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in [a for r in axes for a in r][len(names):]:
        ax.axis("off")
    fig.tight_layout()
    path = os.path.join(results, "loss-curves.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return [path]


def validation_picture(results, logs, plt):
    """Validation success and median |dx| against optimiser step and against seconds, one
    curve per trained method (the last stage of each: the one its evaluation uses)."""
    curves = {}
    for m in ORDER:
        vals = logs.get(m, {}).get("validations", [])
        if vals:
            last = max(v["stage"] for v in vals)
            curves[m] = [v for v in vals if v["stage"] == last]
    if not curves:
        return []
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), squeeze=False)
    for m, vals in curves.items():
        for col, xkey in enumerate(["step", "seconds"]):
            xs = [v[xkey] for v in vals]
            axes[0][col].plot(xs, [100 * v["validation"]["success_rate"] for v in vals],
                              marker="o", markersize=3, label=ROW[m])
            # A validation that localized nothing has no median error: a gap, not a zero.
            med = [v["validation"]["median_abs_dx"] if v["validation"]["localized"] else math.nan
                   for v in vals]
            axes[1][col].plot(xs, med,
                              marker="o", markersize=3, label=ROW[m])
    for col, xlabel in enumerate(["optimiser step", "training seconds"]):
        axes[0][col].set_ylabel(f"validation success (%, {SUCCESS})")
        axes[1][col].set_ylabel("validation median |dx| (m, localized pairs)")
        for row in (0, 1):
            axes[row][col].set_xlabel(xlabel)
            axes[row][col].grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    path = os.path.join(results, "validation-curves.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return [path]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", required=True, help="the --out directory of tools/results/run.sh")
    ap.add_argument("--scale", default="?")
    ap.add_argument("--steps", default="?")
    ap.add_argument("--batch", default="?")
    ap.add_argument("--device", default="?")
    ap.add_argument("--no-pictures", action="store_true")
    args = ap.parse_args()

    evals = load_evals(args.results)
    if not evals:
        print(f"report: no evaluations under {args.results}/eval", file=sys.stderr)
        return 1
    train_md, logs = training_table(args.results)
    zero = zero_motion(args.results, evals)
    summary = {f"{w}/{m}": {k: v for k, v in e.items() if k != "pairs"} for (w, m), e in evals.items()}
    summary.update({f"{w}/zero-motion": z for w, z in zero.items()})
    with open(os.path.join(args.results, "summary.json"), "w") as f:
        json.dump({"scale": args.scale, "steps_per_stage": args.steps, "batch": args.batch,
                   "device": args.device, "evaluations": summary}, f, indent=1)

    pictures, note = [], ""
    if not args.no_pictures:
        try:
            import matplotlib
            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
            pictures = (cdf_pictures(args.results, evals, plt) + loss_picture(args.results, logs, plt) +
                        validation_picture(args.results, logs, plt))
        except ImportError:
            note = "(no matplotlib here: pictures not drawn)\n\n"
    with open(os.path.join(args.results, "report.md"), "w") as f:
        f.write(f"# Results: scale {args.scale}, {args.steps} steps x batch {args.batch} per trained "
                f"stage, {args.device}\n\n")
        f.write(f"RMS and median absolute errors over localized pairs (\"-\": none was "
                f"localized); success = {SUCCESS}; a failure is a pair "
                "without a pose.\n\n" + note)
        f.write(tables(evals, zero))
        if train_md:
            f.write("### Training\n\n" + train_md + "\n")
        for p in pictures:
            f.write(f"![{os.path.basename(p)}]({os.path.basename(p)})\n\n")
    print(f"report: {len(evals)} evaluations, {len(pictures)} pictures -> "
          f"{os.path.join(args.results, 'report.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
