#!/usr/bin/python3
"""Runs a Dockerfile's stages in chroots, for machines without a Docker engine.

Each stage starts from a copy of a root filesystem named on the command line for its FROM
image (a debootstrap tree stands in for debian:bookworm); RUN steps run in that root with
the stage's environment, working directory and user; COPY copies from the build context
(honouring <Dockerfile>.dockerignore) or from an earlier stage's root. What a stage leaves is
its root directory, kept under --work/stages/<name>, with its final ENV/USER/WORKDIR/CMD in
--work/stages/<name>.json.

Only the instructions Noctua's Dockerfiles use are understood (FROM, ARG, ENV, WORKDIR,
COPY, RUN with cache mounts, USER and the metadata-only EXPOSE, CMD, ENTRYPOINT, LABEL);
anything else is an error rather than silently skipped.

  dockerfile_chroot.py --file deploy/docker/cpu.Dockerfile --context . --work DIR \
      --image debian:bookworm=ROOT --image debian:bookworm-slim=ROOT \
      [--build-arg K=V] [--cache /root/.cache/ccache=HOSTDIR] [--prebuilt build=ROOT] \
      [--target runtime]
  dockerfile_chroot.py --check CONTEXT DOCKERFILE...   # static check only (CI)
"""
import argparse
import fnmatch
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import time

DEFAULT_PATH = "/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin"


def log(msg):
    print(f"[dockerfile-chroot] {msg}", flush=True)


def parse_dockerfile(text):
    """Returns [(instruction, argument string, line number)]; joins continuation lines."""
    steps, buf, start = [], "", 0
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.rstrip()
        if not buf and (not line.strip() or line.lstrip().startswith("#")):
            continue
        if buf and line.lstrip().startswith("#"):
            continue  # comment lines inside a continued instruction
        if not buf:
            start = n
        if line.endswith("\\"):
            buf += line[:-1] + " "
            continue
        buf += line
        word, _, rest = buf.strip().partition(" ")
        steps.append((word.upper(), rest.strip(), start))
        buf = ""
    if buf:
        raise SystemExit("Dockerfile ends inside a continued line")
    return steps


_VAR = re.compile(r"\$(?:\{([A-Za-z_][A-Za-z0-9_]*)(?::-([^}]*))?\}|([A-Za-z_][A-Za-z0-9_]*))")


def expand(s, env):
    def sub(m):
        name = m.group(1) or m.group(3)
        val = env.get(name, "")
        if m.group(2) is not None and not val:
            return m.group(2)
        return val
    return _VAR.sub(sub, s)


def parse_kv(arg, env):
    """ENV/ARG arguments: k=v pairs (shell-quoted) or the legacy 'ENV k v' form."""
    parts = shlex.split(arg)
    if parts and "=" not in parts[0]:
        if len(parts) == 1:
            return [(parts[0], None)]
        return [(parts[0], expand(" ".join(parts[1:]), env))]
    out = []
    for p in parts:
        k, _, v = p.partition("=")
        out.append((k, expand(v, env)))
    return out


def load_ignore(dockerfile, context):
    for cand in (dockerfile + ".dockerignore", os.path.join(context, ".dockerignore")):
        if os.path.exists(cand):
            pats = []
            for line in open(cand):
                line = line.strip()
                if line and not line.startswith("#"):
                    pats.append(line.rstrip("/"))
            return pats
    return []


def ignored(rel, patterns):
    parts = rel.split("/")
    for pat in patterns:
        bare = pat[3:] if pat.startswith("**/") else None
        for i in range(1, len(parts) + 1):
            prefix = "/".join(parts[:i])
            if fnmatch.fnmatchcase(prefix, pat):
                return True
            if bare is not None and fnmatch.fnmatchcase(parts[i - 1], bare):
                return True
    return False


def copy_tree_filtered(src, dst, context, patterns):
    """Copies src (inside context) to dst, skipping ignored paths; keeps modes and links."""
    rel_root = os.path.relpath(src, context)
    if os.path.isfile(src) or os.path.islink(src):
        os.makedirs(os.path.dirname(dst) or "/", exist_ok=True)
        shutil.copy2(src, dst, follow_symlinks=False)
        return
    for dirpath, dirnames, filenames in os.walk(src):
        rel_dir = os.path.normpath(os.path.join(rel_root, os.path.relpath(dirpath, src)))
        keep = []
        for d in dirnames:
            rel = os.path.normpath(os.path.join(rel_dir, d))
            if not ignored(rel, patterns):
                keep.append(d)
        dirnames[:] = keep
        out_dir = os.path.join(dst, os.path.relpath(dirpath, src))
        os.makedirs(out_dir, exist_ok=True)
        for f in filenames:
            rel = os.path.normpath(os.path.join(rel_dir, f))
            if ignored(rel, patterns):
                continue
            shutil.copy2(os.path.join(dirpath, f), os.path.join(out_dir, f),
                         follow_symlinks=False)
        for d in keep:  # links to directories are not walked into: copy the link itself
            p = os.path.join(dirpath, d)
            if os.path.islink(p):
                os.makedirs(out_dir, exist_ok=True)
                shutil.copy2(p, os.path.join(out_dir, d), follow_symlinks=False)


def inside(root, path):
    return os.path.join(root, path.lstrip("/"))


class Mounts:
    """proc, dev, resolv.conf and cache mounts for one RUN step; undone even on failure."""

    def __init__(self, root, caches):
        self.root, self.caches, self.done = root, caches, []

    def __enter__(self):
        for what, target, opts in (("proc", "/proc", ["-t", "proc", "proc"]),
                                   ("dev", "/dev", ["--rbind", "/dev"]),
                                   ("sys", "/sys", ["--rbind", "/sys"])):
            t = inside(self.root, target)
            os.makedirs(t, exist_ok=True)
            subprocess.run(["mount", *opts, t], check=True)
            self.done.append(t)
        for target, host in self.caches:
            t = inside(self.root, target)
            os.makedirs(t, exist_ok=True)
            os.makedirs(host, exist_ok=True)
            subprocess.run(["mount", "--bind", host, t], check=True)
            self.done.append(t)
        resolv = inside(self.root, "/etc/resolv.conf")
        if os.path.exists("/etc/resolv.conf"):
            if os.path.islink(resolv) or os.path.exists(resolv):
                os.remove(resolv)
            shutil.copy("/etc/resolv.conf", resolv)
        return self

    def __exit__(self, *exc):
        for t in reversed(self.done):
            subprocess.run(["umount", "-R", "-l", t], check=False)


def release_mounts(root):
    """Unmounts whatever is still mounted under root (a run killed mid-RUN leaves /proc,
    /dev, /sys and cache binds behind) and refuses to go on otherwise: deleting the tree
    with /dev bound inside it would delete the host's device nodes."""
    root = os.path.realpath(root)

    def under():
        with open("/proc/self/mounts") as f:
            points = [line.split()[1].replace("\\040", " ") for line in f]
        return [p for p in points if p.startswith(root + "/")]
    for p in sorted(under(), key=len, reverse=True):
        subprocess.run(["umount", "-R", "-l", p], check=False)
    left = under()
    if left:
        raise SystemExit(f"{root}: still mounted, not deleting: {left}")


def resolve_user(root, user):
    """USER name[:group] or uid[:gid] -> 'uid:gid' via the stage's /etc/passwd."""
    name, _, group = user.partition(":")
    uid = gid = None
    if name.isdigit():
        uid = name
    for line in open(inside(root, "/etc/passwd")):
        f = line.split(":")
        if f[0] == name or f[2] == name:
            uid, gid = f[2], f[3]
            break
    if uid is None:
        raise SystemExit(f"USER {user}: no such user in the stage")
    if group:
        if group.isdigit():
            gid = group
        else:
            for line in open(inside(root, "/etc/group")):
                f = line.split(":")
                if f[0] == group:
                    gid = f[2]
            if gid is None:
                raise SystemExit(f"USER {user}: no such group in the stage")
    return f"{uid}:{gid if gid is not None else uid}"


def run_in_root(root, command, env, workdir, user, caches):
    envv = [f"{k}={v}" for k, v in env.items()]
    os.makedirs(inside(root, workdir), exist_ok=True)
    script = f"cd {shlex.quote(workdir)} && {command}"
    argv = ["chroot"]
    if user and user not in ("root", "0", "0:0"):
        argv.append(f"--userspec={resolve_user(root, user)}")
    argv += [root, "/usr/bin/env", "-i", *envv, "/bin/sh", "-c", script]
    with Mounts(root, caches):
        return subprocess.run(argv).returncode


KNOWN = {"FROM", "ARG", "ENV", "WORKDIR", "USER", "EXPOSE", "CMD", "ENTRYPOINT", "LABEL",
         "COPY", "RUN"}


def static_check(path, context):
    """--check: every instruction is one this interpreter runs, every COPY source exists in
    the context (and is not excluded by the .dockerignore) or names an earlier stage, and
    the last stage runs as a non-root user. Returns a list of problems."""
    problems, stages, user = [], [], None
    patterns = load_ignore(os.path.abspath(path), context)
    args = {}
    for instr, arg, line in parse_dockerfile(open(path).read()):
        where = f"{path}:{line}"
        if instr not in KNOWN:
            problems.append(f"{where}: {instr} is not supported by dockerfile_chroot.py")
        elif instr == "FROM":
            parts = arg.split()
            if len(parts) != 3 or parts[1].upper() != "AS":
                problems.append(f"{where}: name every stage (FROM image AS name)")
            stages.append(parts[-1])
            user = None
        elif instr == "ARG":
            for k, v in parse_kv(arg, args):
                args.setdefault(k, v or "")
        elif instr == "USER":
            user = arg
        elif instr == "COPY":
            words = shlex.split(arg)
            frm = [w.split("=", 1)[1] for w in words if w.startswith("--from=")]
            paths = [w for w in words if not w.startswith("--")]
            if frm:
                if frm[0] not in stages[:-1]:
                    problems.append(f"{where}: --from={frm[0]} is not an earlier stage")
                continue
            for src in paths[:-1]:
                if src == ".":
                    continue
                if not os.path.exists(os.path.join(context, src)):
                    problems.append(f"{where}: COPY source {src} not in the context")
                elif ignored(os.path.normpath(src), patterns):
                    problems.append(f"{where}: COPY source {src} is excluded by .dockerignore")
    if user is None or user.split(":")[0] in ("root", "0"):
        problems.append(f"{path}: the final stage must set a non-root USER")
    return problems


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--check":
        context = sys.argv[2]
        problems = [p for f in sys.argv[3:] for p in static_check(f, context)]
        for p in problems:
            print(p)
        print(f"dockerfile check: {len(sys.argv) - 3} Dockerfile(s), {len(problems)} problems")
        return 1 if problems else 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", required=True)
    ap.add_argument("--context", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--image", action="append", default=[], help="NAME=ROOTFS for FROM NAME")
    ap.add_argument("--build-arg", action="append", default=[])
    ap.add_argument("--cache", action="append", default=[],
                    help="TARGET=HOSTDIR: bind HOSTDIR for RUN --mount=type=cache,target=TARGET")
    ap.add_argument("--prebuilt", action="append", default=[],
                    help="STAGE=ROOT: skip stage STAGE and use ROOT for COPY --from=STAGE")
    ap.add_argument("--target", help="last stage to build (default: the last one)")
    a = ap.parse_args()

    images = dict(x.split("=", 1) for x in a.image)
    build_args = dict(x.split("=", 1) for x in a.build_arg)
    caches = dict(x.split("=", 1) for x in a.cache)
    prebuilt = dict(x.split("=", 1) for x in a.prebuilt)
    context = os.path.abspath(a.context)
    patterns = load_ignore(os.path.abspath(a.file), context)
    steps = parse_dockerfile(open(a.file).read())
    os.makedirs(os.path.join(a.work, "stages"), exist_ok=True)

    global_args = {}
    stage_roots = {}
    stage = None  # dict while inside a stage
    skipping = False
    t_all = time.time()

    def finish(st):
        if st is None or skipping:
            return
        meta = {k: st[k] for k in ("name", "env", "user", "workdir", "cmd", "entrypoint",
                                   "expose")}
        with open(os.path.join(a.work, "stages", st["name"] + ".json"), "w") as f:
            json.dump(meta, f, indent=1)
        log(f"stage {st['name']}: done in {time.time() - st['t0']:.0f} s -> {st['root']}")

    for instr, arg, line in steps:
        where = f"{a.file}:{line} {instr}"
        if instr == "FROM":
            finish(stage)
            if stage is not None and a.target and stage["name"] == a.target:
                stage = None
                break
            parts = expand(arg, global_args).split()
            image = parts[0]
            name = parts[2] if len(parts) >= 3 and parts[1].upper() == "AS" else str(len(stage_roots))
            root = os.path.join(a.work, "stages", name)
            stage = {"name": name, "root": root, "env": {"PATH": DEFAULT_PATH},
                     "args": {}, "user": "root", "workdir": "/", "cmd": None,
                     "entrypoint": None, "expose": [], "t0": time.time()}
            stage_roots[name] = root
            skipping = name in prebuilt
            if skipping:
                stage_roots[name] = os.path.abspath(prebuilt[name])
                log(f"stage {name}: prebuilt, using {stage_roots[name]}")
                continue
            if image not in images:
                raise SystemExit(f"{where}: no root filesystem given for image {image} (--image)")
            log(f"stage {name}: FROM {image} (copy of {images[image]})")
            if os.path.exists(root):
                release_mounts(root)
                shutil.rmtree(root)
            subprocess.run(["cp", "-a", images[image], root], check=True)
            continue
        if stage is None:
            if instr != "ARG":
                raise SystemExit(f"{where}: only ARG may come before the first FROM")
            for k, v in parse_kv(arg, global_args):
                global_args[k] = build_args.get(k, v if v is not None else "")
            continue
        if skipping:
            continue
        # Variables visible to this stage's instructions: its ARGs, then its ENV.
        scope = {**stage["args"], **stage["env"]}
        if instr == "ARG":
            for k, v in parse_kv(arg, scope):
                if k in build_args:
                    v = build_args[k]
                elif v is None:
                    v = global_args.get(k, "")
                stage["args"][k] = v
        elif instr == "ENV":
            for k, v in parse_kv(arg, scope):
                stage["env"][k] = v or ""
        elif instr == "WORKDIR":
            wd = expand(arg, scope)
            stage["workdir"] = wd if wd.startswith("/") else os.path.join(stage["workdir"], wd)
            os.makedirs(inside(stage["root"], stage["workdir"]), exist_ok=True)
        elif instr == "USER":
            stage["user"] = expand(arg, scope)
        elif instr in ("EXPOSE",):
            stage["expose"] += expand(arg, scope).split()
        elif instr in ("CMD", "ENTRYPOINT"):
            stage[instr.lower()] = json.loads(arg) if arg.startswith("[") else arg
        elif instr == "LABEL":
            pass
        elif instr == "COPY":
            words = shlex.split(arg)
            opts = [w for w in words if w.startswith("--")]
            paths = [expand(w, scope) for w in words if not w.startswith("--")]
            src_root, filt = context, patterns
            for o in opts:
                if o.startswith("--from="):
                    src_root, filt = stage_roots[o.split("=", 1)[1]], []
                elif not o.startswith("--chown=") and not o.startswith("--chmod="):
                    raise SystemExit(f"{where}: unsupported option {o}")
            *srcs, dest = paths
            for s in srcs:
                src = os.path.join(src_root, s.lstrip("/"))
                if not os.path.exists(src):
                    raise SystemExit(f"{where}: {s} does not exist")
                if os.path.isdir(src):
                    target = inside(stage["root"], dest)  # a directory's contents
                elif dest.endswith("/"):
                    target = inside(stage["root"], os.path.join(dest, os.path.basename(s)))
                else:
                    target = inside(stage["root"], dest)
                copy_tree_filtered(src, target, src_root, filt)
            log(f"COPY {' '.join(paths)}")
        elif instr == "RUN":
            mounts = []
            rest = arg
            while rest.startswith("--"):
                opt, _, rest = rest.partition(" ")
                rest = rest.lstrip()
                if not opt.startswith("--mount="):
                    raise SystemExit(f"{where}: unsupported option {opt}")
                fields = dict(f.split("=", 1) for f in opt[len("--mount="):].split(","))
                if fields.get("type") != "cache":
                    raise SystemExit(f"{where}: only cache mounts are supported")
                target = fields["target"]
                host = caches.get(target, os.path.join(a.work, "cache", target.strip("/").replace("/", "_")))
                mounts.append((target, os.path.abspath(host)))
            env = {**stage["args"], **stage["env"]}
            if stage["user"] in ("root", "0", "0:0"):
                env.setdefault("HOME", "/root")
            log(f"RUN (line {line}) {rest[:100]}{'...' if len(rest) > 100 else ''}")
            t0 = time.time()
            rc = run_in_root(stage["root"], rest, env, stage["workdir"], stage["user"], mounts)
            log(f"RUN (line {line}) exit {rc} after {time.time() - t0:.0f} s")
            if rc != 0:
                raise SystemExit(f"{where}: failed with exit {rc}")
        else:
            raise SystemExit(f"{where}: instruction not supported by this interpreter")
    finish(stage)
    log(f"all stages done in {time.time() - t_all:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
