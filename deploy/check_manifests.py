#!/usr/bin/python3
"""Structural check of Noctua's Kubernetes manifests, without a cluster.

Reads each kustomization directory given (its resources and generators), and checks what a
Kubernetes 1.27+ API server and kubelet would refuse or silently get wrong, for the kinds
the manifests use (Namespace, PersistentVolumeClaim, ConfigMap, Secret, Service,
Deployment, Job):
  - apiVersion and kind known and matching; metadata.name a DNS-1123 name; no duplicates;
  - Deployment: selector.matchLabels present and a subset of the template's labels;
    template restartPolicy Always; Recreate or RollingUpdate strategy;
  - Job: restartPolicy OnFailure or Never; completionMode Indexed needs completions;
    parallelism <= completions;
  - pod specs: unique container names; image and name on every container; ports are
    integers 1..65535 with names of at most 15 characters, unique per pod; probes have
    exactly one handler, and a grpc handler is {port: int[, service: str]}; every container
    has resources.limits with cpu and memory, requests <= limits, extended resources
    (nvidia.com/gpu) with requests equal to limits; every volumeMount names a volume, every
    volume is used; $(VAR) in args/command names an env entry of the container;
  - references resolve to objects in the same namespace: Secrets (volumes, secretKeyRef,
    envFrom), ConfigMaps (volumes, configMapKeyRef with an existing key, envFrom),
    PersistentVolumeClaims; PVCs have accessModes and a storage request;
  - Service: selector matches the labels of some pod template, every targetPort names (or
    numbers) a port of those pods;
  - kustomization: every listed file exists, every YAML file of the directory is listed.
Objects a kustomization's generators make count as defined (with their keys). Several
directories are checked together (the training kustomization uses the base's objects).

  check_manifests.py DIR [DIR...]      # exit 1 and one line per problem
  check_manifests.py --self-test DIR...  # the manifests pass, and each of a set of broken
                                         # copies is rejected with the expected problem
"""
import copy
import os
import re
import sys

import yaml

API = {
    "Namespace": "v1", "PersistentVolumeClaim": "v1", "ConfigMap": "v1", "Secret": "v1",
    "Service": "v1", "Deployment": "apps/v1", "Job": "batch/v1",
}
NAMESPACED = {k for k in API if k != "Namespace"}
DNS1123 = re.compile(r"^[a-z0-9]([-a-z0-9]*[a-z0-9])?(\.[a-z0-9]([-a-z0-9]*[a-z0-9])?)*$")
LABEL_NAME = re.compile(r"^[a-z0-9]([-a-z0-9]*[a-z0-9])?$")
PORT_NAME = re.compile(r"^[a-z0-9]([-a-z0-9]*[a-z0-9])?$")
VAR_REF = re.compile(r"\$\(([A-Za-z_][A-Za-z0-9_]*)\)")
PROBE_HANDLERS = ("exec", "httpGet", "tcpSocket", "grpc")


def quantity(q):
    """Kubernetes quantity -> float (cpu cores, bytes, counts)."""
    s = str(q)
    m = re.fullmatch(r"([0-9.]+)([a-zA-Z]*)", s)
    if not m:
        raise ValueError(f"not a quantity: {q!r}")
    num, suf = float(m.group(1)), m.group(2)
    mult = {"": 1, "m": 1e-3, "k": 1e3, "M": 1e6, "G": 1e9, "T": 1e12, "Ki": 2**10,
            "Mi": 2**20, "Gi": 2**30, "Ti": 2**40}
    if suf not in mult:
        raise ValueError(f"unknown quantity suffix in {q!r}")
    return num * mult[suf]


class Manifests:
    def __init__(self):
        self.objects = []     # (source, object)
        self.problems = []
        self.generated = []   # (kind, namespace, name, keys)

    def problem(self, where, msg):
        self.problems.append(f"{where}: {msg}")


def load_kustomization(d, m):
    kpath = os.path.join(d, "kustomization.yaml")
    if not os.path.exists(kpath):
        m.problem(d, "no kustomization.yaml")
        return
    k = yaml.safe_load(open(kpath))
    where = kpath
    if k.get("apiVersion") != "kustomize.config.k8s.io/v1beta1" or k.get("kind") != "Kustomization":
        m.problem(where, "apiVersion/kind must be kustomize.config.k8s.io/v1beta1 Kustomization")
    ns = k.get("namespace")
    listed = set()
    for r in k.get("resources", []):
        p = os.path.join(d, r)
        listed.add(os.path.normpath(p))
        if not os.path.isfile(p):
            m.problem(where, f"resource {r} does not exist")
            continue
        for i, doc in enumerate(yaml.safe_load_all(open(p))):
            if doc is None:
                continue
            doc = copy.deepcopy(doc)
            if ns and doc.get("kind") in NAMESPACED:
                doc.setdefault("metadata", {})["namespace"] = ns
            m.objects.append((f"{p}#{i}", doc))
    for gen_kind, key in (("ConfigMap", "configMapGenerator"), ("Secret", "secretGenerator")):
        for g in k.get(key, []):
            keys = set()
            for f in g.get("files", []):
                name, _, path = f.partition("=")
                if not path:
                    path, name = name, os.path.basename(name)
                keys.add(name)
                full = os.path.normpath(os.path.join(d, path))
                listed.add(full)
                if not os.path.isfile(full) and gen_kind != "Secret":
                    m.problem(where, f"{key} {g.get('name')}: file {path} does not exist")
            for lit in g.get("literals", []):
                keys.add(lit.split("=", 1)[0])
            if "name" not in g:
                m.problem(where, f"{key} entry without a name")
            m.generated.append((gen_kind, ns or "default", g.get("name"), keys))
    # Secret files are made at deploy time (make-token.sh): they are listed, not required.
    for f in sorted(os.listdir(d)):
        p = os.path.normpath(os.path.join(d, f))
        if f.endswith((".yaml", ".yml")) and f != "kustomization.yaml" and p not in listed:
            m.problem(p, "not listed in kustomization.yaml (kubectl apply -k would skip it)")


def pod_templates(m):
    """(source, object, template) for every workload."""
    for src, o in m.objects:
        if o.get("kind") in ("Deployment", "Job"):
            yield src, o, (o.get("spec") or {}).get("template") or {}


def check_object_basics(m):
    seen = set()
    for src, o in m.objects:
        kind, api = o.get("kind"), o.get("apiVersion")
        if kind not in API:
            m.problem(src, f"kind {kind!r} is not one this checker knows")
            continue
        if api != API[kind]:
            m.problem(src, f"{kind} needs apiVersion {API[kind]} (got {api!r})")
        md = o.get("metadata") or {}
        name = md.get("name")
        if not name or not DNS1123.match(str(name)) or len(str(name)) > 253:
            m.problem(src, f"metadata.name {name!r} is not a DNS-1123 name")
        if kind in ("Service", "Namespace") and name and (len(name) > 63 or not LABEL_NAME.match(name)):
            m.problem(src, f"{kind} name {name!r} must be a DNS-1123 label")
        for lk, lv in (md.get("labels") or {}).items():
            if not isinstance(lv, str) or len(lv) > 63:
                m.problem(src, f"label {lk} must be a string of at most 63 characters")
        key = (kind, md.get("namespace"), name)
        if key in seen:
            m.problem(src, f"duplicate {kind} {name}")
        seen.add(key)


def defined(m, kind, ns, name):
    for src, o in m.objects:
        md = o.get("metadata") or {}
        if o.get("kind") == kind and md.get("name") == name and md.get("namespace") == ns:
            keys = set((o.get("data") or {}).keys()) | set((o.get("stringData") or {}).keys())
            return keys
    for gk, gns, gname, keys in m.generated:
        if gk == kind and gns == ns and gname == name:
            return keys
    return None


def check_resources(m, where, c):
    res = c.get("resources") or {}
    limits, requests = res.get("limits") or {}, res.get("requests") or {}
    for r in ("cpu", "memory"):
        if r not in limits:
            m.problem(where, f"resources.limits.{r} missing")
    for r, v in requests.items():
        try:
            if r in limits and quantity(v) > quantity(limits[r]):
                m.problem(where, f"resources.requests.{r} {v} exceeds the limit {limits[r]}")
        except ValueError as e:
            m.problem(where, str(e))
    for r in set(limits) | set(requests):
        if "/" in r and r in requests and r in limits and str(requests[r]) != str(limits[r]):
            m.problem(where, f"extended resource {r}: requests must equal limits")
        if "/" in r and r in requests and r not in limits:
            m.problem(where, f"extended resource {r}: needs a limit")


def check_probe(m, where, name, p, ports):
    handlers = [h for h in PROBE_HANDLERS if h in p]
    if len(handlers) != 1:
        m.problem(where, f"{name}: needs exactly one handler of {PROBE_HANDLERS} (got {handlers})")
        return
    if "grpc" in p:
        g = p["grpc"]
        if not isinstance(g, dict) or set(g) - {"port", "service"} or "port" not in g:
            m.problem(where, f"{name}.grpc must be {{port: int[, service: str]}} (got {g!r})")
            return
        if not isinstance(g["port"], int) or isinstance(g["port"], bool):
            m.problem(where, f"{name}.grpc.port must be an integer (named ports are not allowed)")
        elif g["port"] not in ports.values():
            m.problem(where, f"{name}.grpc.port {g['port']} is not a containerPort")
        if "service" in g and not isinstance(g["service"], str):
            m.problem(where, f"{name}.grpc.service must be a string")
    for f in ("periodSeconds", "failureThreshold", "initialDelaySeconds", "timeoutSeconds"):
        if f in p and (not isinstance(p[f], int) or p[f] < (0 if f == "initialDelaySeconds" else 1)):
            m.problem(where, f"{name}.{f} must be a positive integer")


def check_pod(m, src, o, t):
    kind = o["kind"]
    spec = t.get("spec") or {}
    ns = (o.get("metadata") or {}).get("namespace")
    rp = spec.get("restartPolicy", "Always")
    if kind == "Deployment" and rp != "Always":
        m.problem(src, "a Deployment's pods must have restartPolicy Always")
    if kind == "Job" and rp not in ("OnFailure", "Never"):
        m.problem(src, "a Job's pods need restartPolicy OnFailure or Never")
    volumes = {}
    for v in spec.get("volumes") or []:
        if v.get("name") in volumes:
            m.problem(src, f"duplicate volume {v.get('name')}")
        volumes[v.get("name")] = v
        if "secret" in v:
            sn = v["secret"].get("secretName")
            keys = defined(m, "Secret", ns, sn)
            if keys is None:
                m.problem(src, f"volume {v['name']}: Secret {sn!r} is not defined in the manifests")
            else:
                # A pod mounts only the keys its role needs (one token per role): each must exist.
                for item in v["secret"].get("items") or []:
                    if item.get("key") not in keys:
                        m.problem(src, f"volume {v['name']}: Secret {sn} has no key {item.get('key')!r}")
        if "configMap" in v:
            cn = v["configMap"].get("name")
            if defined(m, "ConfigMap", ns, cn) is None:
                m.problem(src, f"volume {v['name']}: ConfigMap {cn!r} is not defined in the manifests")
        if "persistentVolumeClaim" in v:
            cl = v["persistentVolumeClaim"].get("claimName")
            if defined(m, "PersistentVolumeClaim", ns, cl) is None:
                m.problem(src, f"volume {v['name']}: PersistentVolumeClaim {cl!r} is not defined")
        if "emptyDir" in v and (v["emptyDir"] or {}).get("medium") not in (None, "", "Memory"):
            m.problem(src, f"volume {v['name']}: emptyDir.medium must be Memory or empty")
    used = set()
    containers = spec.get("containers") or []
    if not containers:
        m.problem(src, "pod template has no containers")
    names, pod_ports = set(), {}
    for c in containers + (spec.get("initContainers") or []):
        cname = c.get("name")
        where = f"{src} container {cname}"
        if not cname or not LABEL_NAME.match(cname):
            m.problem(where, "container name must be a DNS-1123 label")
        if cname in names:
            m.problem(where, "duplicate container name")
        names.add(cname)
        if not c.get("image"):
            m.problem(where, "image missing")
        ports = {}
        for p in c.get("ports") or []:
            cp = p.get("containerPort")
            if not isinstance(cp, int) or not 1 <= cp <= 65535:
                m.problem(where, f"containerPort {cp!r} must be an integer in 1..65535")
            pn = p.get("name")
            if pn is not None:
                if len(pn) > 15 or not PORT_NAME.match(pn):
                    m.problem(where, f"port name {pn!r}: at most 15 lowercase alphanumerics and '-'")
                if pn in pod_ports:
                    m.problem(where, f"port name {pn} used twice in the pod")
                ports[pn] = cp
                pod_ports[pn] = cp
            else:
                ports[f"#{cp}"] = cp
                pod_ports[f"#{cp}"] = cp
        for probe in ("livenessProbe", "readinessProbe", "startupProbe"):
            if probe in c:
                check_probe(m, where, probe, c[probe], ports)
        check_resources(m, where, c)
        env_names = set()
        for e in c.get("env") or []:
            env_names.add(e.get("name"))
            vf = e.get("valueFrom") or {}
            if "secretKeyRef" in vf:
                r = vf["secretKeyRef"]
                keys = defined(m, "Secret", ns, r.get("name"))
                if keys is None:
                    m.problem(where, f"env {e['name']}: Secret {r.get('name')!r} is not defined")
                elif r.get("key") not in keys:
                    m.problem(where, f"env {e['name']}: Secret {r.get('name')} has no key {r.get('key')!r}")
            if "configMapKeyRef" in vf:
                r = vf["configMapKeyRef"]
                keys = defined(m, "ConfigMap", ns, r.get("name"))
                if keys is None:
                    m.problem(where, f"env {e['name']}: ConfigMap {r.get('name')!r} is not defined")
                elif r.get("key") not in keys:
                    m.problem(where, f"env {e['name']}: ConfigMap {r.get('name')} has no key {r.get('key')!r}")
        for ef in c.get("envFrom") or []:
            for k, kind_ in (("secretRef", "Secret"), ("configMapRef", "ConfigMap")):
                if k in ef and defined(m, kind_, ns, ef[k].get("name")) is None:
                    m.problem(where, f"envFrom: {kind_} {ef[k].get('name')!r} is not defined")
        for field in ("command", "args"):
            for a in c.get(field) or []:
                if not isinstance(a, str):
                    m.problem(where, f"{field} entries must be strings (got {a!r})")
                    continue
                for var in VAR_REF.findall(a):
                    if var not in env_names:
                        m.problem(where, f"{field} uses $({var}), which env does not define")
        for vm in c.get("volumeMounts") or []:
            if vm.get("name") not in volumes:
                m.problem(where, f"volumeMount {vm.get('name')!r} names no volume of the pod")
            if not str(vm.get("mountPath", "")).startswith("/"):
                m.problem(where, f"volumeMount {vm.get('name')}: mountPath must be absolute")
            used.add(vm.get("name"))
    for v in volumes:
        if v not in used:
            m.problem(src, f"volume {v} is mounted by no container")
    return pod_ports


def check_workloads(m):
    pods = []  # (namespace, labels, ports)
    for src, o, t in pod_templates(m):
        spec = o.get("spec") or {}
        labels = (t.get("metadata") or {}).get("labels") or {}
        if o["kind"] == "Deployment":
            sel = (spec.get("selector") or {}).get("matchLabels")
            if not sel:
                m.problem(src, "Deployment needs spec.selector.matchLabels")
            elif any(labels.get(k) != v for k, v in sel.items()):
                m.problem(src, f"selector {sel} does not match the template's labels {labels}")
            st = (spec.get("strategy") or {}).get("type", "RollingUpdate")
            if st not in ("Recreate", "RollingUpdate"):
                m.problem(src, f"strategy.type {st!r}")
            if not isinstance(spec.get("replicas", 1), int):
                m.problem(src, "replicas must be an integer")
        if o["kind"] == "Job":
            mode = spec.get("completionMode", "NonIndexed")
            if mode not in ("NonIndexed", "Indexed"):
                m.problem(src, f"completionMode {mode!r}")
            if mode == "Indexed" and not isinstance(spec.get("completions"), int):
                m.problem(src, "completionMode Indexed needs an integer spec.completions")
            if isinstance(spec.get("completions"), int) and spec.get("parallelism", 1) > spec["completions"]:
                m.problem(src, "parallelism exceeds completions")
            if "selector" in spec and not spec.get("manualSelector"):
                m.problem(src, "a Job's selector is generated: set none (or manualSelector)")
        ports = check_pod(m, src, o, t)
        pods.append(((o.get("metadata") or {}).get("namespace"), labels, ports))
    return pods


def check_services_and_claims(m, pods):
    for src, o in m.objects:
        ns = (o.get("metadata") or {}).get("namespace")
        spec = o.get("spec") or {}
        if o.get("kind") == "Service":
            sel = spec.get("selector") or {}
            if not sel:
                m.problem(src, "Service without a selector (no endpoints would be made)")
                continue
            match = [p for p in pods if p[0] == ns and all(p[1].get(k) == v for k, v in sel.items())]
            if not match:
                m.problem(src, f"selector {sel} matches no pod template")
            for port in spec.get("ports") or []:
                if not isinstance(port.get("port"), int):
                    m.problem(src, f"port {port.get('name')}: port must be an integer")
                tp = port.get("targetPort", port.get("port"))
                for _, _, ports in match:
                    ok = tp in ports if isinstance(tp, str) else tp in ports.values()
                    if not ok:
                        m.problem(src, f"targetPort {tp!r} is not a port of the selected pods")
                if len(spec.get("ports") or []) > 1 and not port.get("name"):
                    m.problem(src, "every port of a multi-port Service needs a name")
        if o.get("kind") == "PersistentVolumeClaim":
            modes = spec.get("accessModes") or []
            if not modes or set(modes) - {"ReadWriteOnce", "ReadOnlyMany", "ReadWriteMany",
                                          "ReadWriteOncePod"}:
                m.problem(src, f"accessModes {modes!r}")
            if "storage" not in ((spec.get("resources") or {}).get("requests") or {}):
                m.problem(src, "resources.requests.storage missing")


def check(dirs, preloaded=None):
    m = Manifests()
    if preloaded is None:
        for d in dirs:
            load_kustomization(d, m)
    else:
        m.objects, m.generated = preloaded
    check_object_basics(m)
    pods = check_workloads(m)
    check_services_and_claims(m, pods)
    return m


def find(m, kind, name):
    for _, o in m.objects:
        if o.get("kind") == kind and o["metadata"]["name"] == name:
            return o
    raise KeyError(f"{kind} {name} not in the manifests")


def container(o, i=0):
    return o["spec"]["template"]["spec"]["containers"][i]


# Each case breaks one thing in a copy of the real manifests; the check must say so.
SELF_TESTS = [
    ("Deployment selector differs from the template labels",
     lambda m: find(m, "Deployment", "noctua-localizer")["spec"]["selector"]["matchLabels"]
     .update({"app.kubernetes.io/component": "other"}), "does not match the template's labels"),
    ("grpc probe with a named port",
     lambda m: container(find(m, "Deployment", "noctua-localizer"))["readinessProbe"]["grpc"]
     .update({"port": "grpc"}), "named ports are not allowed"),
    ("grpc probe in the httpGet shape",
     lambda m: container(find(m, "Deployment", "noctua-coordinator"))["livenessProbe"]["grpc"]
     .update({"path": "/healthz"}), "grpc must be {port: int"),
    ("two probe handlers",
     lambda m: container(find(m, "Deployment", "noctua-coordinator"))["livenessProbe"]
     .update({"tcpSocket": {"port": 50051}}), "exactly one handler"),
    ("no memory limit",
     lambda m: container(find(m, "Job", "noctua-workers"))["resources"]["limits"].pop("memory"),
     "resources.limits.memory missing"),
    ("GPU request differs from its limit",
     lambda m: container(find(m, "Job", "noctua-workers"))["resources"]["requests"]
     .update({"nvidia.com/gpu": 2}), "requests must equal limits"),
    ("Secret key that is not defined",
     lambda m: find(m, "Job", "noctua-workers")["spec"]["template"]["spec"]["volumes"][1]["secret"]
     ["items"][0].update({"key": "workers-token"}), "Secret noctua-token has no key 'workers-token'"),
    ("Secret that is not defined",
     lambda m: find(m, "Job", "noctua-workers")["spec"]["template"]["spec"]["volumes"][1]["secret"]
     .update({"secretName": "noctua-tokens"}), "Secret 'noctua-tokens' is not defined"),
    ("ConfigMap key that does not exist",
     lambda m: container(find(m, "Job", "noctua-workers"))["env"][0]["valueFrom"]["configMapKeyRef"]
     .update({"key": "job-id"}), "has no key 'job-id'"),
    ("PVC that is not defined",
     lambda m: find(m, "Deployment", "noctua-coordinator")["spec"]["template"]["spec"]["volumes"][0]
     ["persistentVolumeClaim"].update({"claimName": "state"}), "PersistentVolumeClaim 'state'"),
    ("Service selector that matches no pod",
     lambda m: find(m, "Service", "noctua-coordinator")["spec"]["selector"]
     .update({"app.kubernetes.io/component": "coordinater"}), "matches no pod template"),
    ("Service targetPort that no pod has",
     lambda m: find(m, "Service", "noctua-localizer")["spec"]["ports"][1]
     .update({"targetPort": "prometheus"}), "targetPort 'prometheus'"),
    ("indexed Job without completions",
     lambda m: find(m, "Job", "noctua-workers")["spec"].pop("completions"),
     "Indexed needs an integer spec.completions"),
    ("Job with restartPolicy Always",
     lambda m: find(m, "Job", "noctua-workers")["spec"]["template"]["spec"]
     .update({"restartPolicy": "Always"}), "restartPolicy OnFailure or Never"),
    ("volumeMount of a volume that does not exist",
     lambda m: container(find(m, "Job", "noctua-workers"))["volumeMounts"][2]
     .update({"name": "shm"}), "volumeMount 'shm' names no volume"),
    ("args using an undefined env variable",
     lambda m: container(find(m, "Job", "noctua-workers"))["args"]
     .append("--rank=$(JOB_COMPLETION_INDEX)"), "$(JOB_COMPLETION_INDEX)"),
    ("wrong apiVersion",
     lambda m: find(m, "Deployment", "noctua-coordinator").update({"apiVersion": "extensions/v1beta1"}),
     "needs apiVersion apps/v1"),
    ("missing image",
     lambda m: container(find(m, "Deployment", "noctua-coordinator")).pop("image"), "image missing"),
    ("port name over 15 characters",
     lambda m: container(find(m, "Deployment", "noctua-localizer"))["ports"][1]
     .update({"name": "prometheus-metrics"}), "at most 15"),
]


def self_test(dirs):
    base = Manifests()
    for d in dirs:
        load_kustomization(d, base)
    clean = check(dirs, (copy.deepcopy(base.objects), base.generated))
    if base.problems or clean.problems:
        print("self-test: the real manifests do not pass:", *(base.problems + clean.problems),
              sep="\n  ")
        return 1
    failed = 0
    for what, mutate, expect in SELF_TESTS:
        objs = copy.deepcopy(base.objects)
        m = Manifests()
        m.objects, m.generated = objs, base.generated
        mutate(m)
        r = check(dirs, (m.objects, m.generated))
        hit = [p for p in r.problems if expect in p]
        print(f"self-test: {'ok  ' if hit else 'FAIL'} {what}: "
              f"{hit[0] if hit else 'not rejected; got ' + repr(r.problems)}")
        failed += not hit
    print(f"self-test: {len(SELF_TESTS) - failed} of {len(SELF_TESTS)} broken manifests rejected")
    return 1 if failed else 0


def main(argv):
    if argv and argv[0] == "--self-test":
        return self_test(argv[1:])
    m = check(argv)
    for p in m.problems:
        print(p)
    kinds = sorted({o.get("kind") for _, o in m.objects})
    print(f"check_manifests: {len(m.objects)} objects ({', '.join(kinds)}) + "
          f"{len(m.generated)} generated, {len(m.problems)} problems")
    return 1 if m.problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
