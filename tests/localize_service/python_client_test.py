#!/usr/bin/python3
"""An independent client of noctua.v1.Localization: Debian's python3-grpcio with stubs that
grpc_tools.protoc generates from proto/ at test time (into a temporary directory).

It starts noctua-localizer (port 0), sends the PNG bytes of a rendered pair through
LocalizePair, and checks that the pose equals what `noctua localize --json` computes locally for
the same files; that a corrupt image is INVALID_ARGUMENT naming the field while the next good
call succeeds; that health says SERVING; and that SIGTERM stops the server with exit code 0.

  python_client_test.py --proto-dir DIR --bin-dir DIR --test-bin-dir DIR
"""
import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time

RIG = ["--set", "features.classical.sgbm.num_disparities=32", "--set", "ransac.inlier_threshold=0.3"]


def fail(msg):
    print("python_client_test: FAILED: " + msg, file=sys.stderr)
    sys.exit(1)


def generate_stubs(proto_dir, out_dir):
    protos = ["noctua/v1/common.proto", "noctua/v1/localization.proto"]
    cmd = [sys.executable, "-m", "grpc_tools.protoc", "-I" + proto_dir, "-I/usr/include",
           "--python_out=" + out_dir, "--grpc_python_out=" + out_dir] + [os.path.join(proto_dir, p) for p in protos]
    subprocess.run(cmd, check=True)
    # grpc/health/v1/health.proto would become the module grpc.health.v1, which the installed
    # grpc package shadows: generate it under another module path (the proto package, and so
    # the service name grpc.health.v1.Health, stays the same).
    health_dir = os.path.join(out_dir, "health_proto")
    os.makedirs(os.path.join(health_dir, "noctua_health"))
    with open(os.path.join(proto_dir, "grpc/health/v1/health.proto")) as src, \
            open(os.path.join(health_dir, "noctua_health/health.proto"), "w") as dst:
        dst.write(src.read())
    subprocess.run([sys.executable, "-m", "grpc_tools.protoc", "-I" + health_dir, "--python_out=" + out_dir,
                    "--grpc_python_out=" + out_dir, os.path.join(health_dir, "noctua_health/health.proto")],
                   check=True)
    sys.path.insert(0, out_dir)


def wait_for_file(path, timeout_s):
    end = time.time() + timeout_s
    while time.time() < end:
        try:
            with open(path) as f:
                text = f.read().strip()
            if text:
                return int(text)
        except (OSError, ValueError):
            pass
        time.sleep(0.05)
    return 0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--proto-dir", required=True)
    ap.add_argument("--bin-dir", required=True)
    ap.add_argument("--test-bin-dir", required=True)
    args = ap.parse_args()

    work = tempfile.mkdtemp(prefix="noctua_pyclient_")
    generate_stubs(args.proto_dir, work)
    import grpc  # noqa: E402  (after the stubs exist)
    from noctua_health import health_pb2, health_pb2_grpc  # noqa: E402
    from noctua.v1 import common_pb2, localization_pb2, localization_pb2_grpc  # noqa: E402

    pair = os.path.join(work, "pair")
    subprocess.run([os.path.join(args.test_bin_dir, "write_test_pair"), pair], check=True,
                   stdout=subprocess.DEVNULL)
    files = {k: os.path.join(pair, k + ".png") for k in ("source_left", "source_right", "target_left", "target_right")}
    with open(os.path.join(pair, "calibration.json")) as f:
        calib = json.load(f)

    # The reference: the same files localized in-process by the C++ CLI.
    local = subprocess.run(
        [os.path.join(args.bin_dir, "noctua"), "--log-level", "warn"] + RIG +
        ["localize", "--method", "sift", "--json", "--calib", os.path.join(pair, "calibration.json"),
         "--source-left", files["source_left"], "--source-right", files["source_right"],
         "--target-left", files["target_left"], "--target-right", files["target_right"]],
        check=True, capture_output=True, text=True)
    reference = json.loads(local.stdout)
    if reference["outcome"] != "localized":
        fail("the local reference did not localize: " + local.stdout)

    port_file = os.path.join(work, "port")
    log = open(os.path.join(work, "server.log"), "w")
    server = subprocess.Popen(
        [os.path.join(args.bin_dir, "noctua-localizer"), "--listen", "127.0.0.1:0", "--port-file", port_file,
         "--method", "sift", "--log-level", "warn"] + RIG, stdout=log, stderr=subprocess.STDOUT)
    try:
        port = wait_for_file(port_file, 30)
        if not port:
            fail("the server wrote no port")
        channel = grpc.insecure_channel("127.0.0.1:%d" % port)
        health = health_pb2_grpc.HealthStub(channel)
        for _ in range(600):
            if health.Check(health_pb2.HealthCheckRequest(), timeout=10).status == \
                    health_pb2.HealthCheckResponse.SERVING:
                break
            time.sleep(0.05)
        else:
            fail("never SERVING")

        def stereo_pair(prefix):
            with open(files[prefix + "_left"], "rb") as l, open(files[prefix + "_right"], "rb") as r:
                return localization_pb2.StereoPair(
                    left=localization_pb2.Image(encoded=l.read()),
                    right=localization_pb2.Image(encoded=r.read()),
                    calibration=common_pb2.StereoCalibration(
                        fu=calib["fu"], fv=calib["fv"], cu=calib["cu"], cv=calib["cv"], baseline=calib["baseline"]))

        stub = localization_pb2_grpc.LocalizationStub(channel)
        request = localization_pb2.LocalizePairRequest(source=stereo_pair("source"), target=stereo_pair("target"))
        response = stub.LocalizePair(request, timeout=60)
        if response.outcome != localization_pb2.OUTCOME_LOCALIZED:
            fail("not localized: %s" % response)
        got = list(response.T_target_source.matrix)
        want = reference["T_target_source"]
        worst = max(abs(a - b) for a, b in zip(got, want))
        if len(got) != 16 or worst > 1e-9:
            fail("RPC pose %s differs from the local pose %s (max %g)" % (got, want, worst))
        if response.inliers != reference["inliers"]:
            fail("inliers %d != %d" % (response.inliers, reference["inliers"]))
        if abs(response.T_target_source.translation[2] - got[11]) > 0 or len(response.T_target_source.quaternion) != 4:
            fail("translation/quaternion disagree with the matrix")

        bad = localization_pb2.LocalizePairRequest()
        bad.CopyFrom(request)
        bad.target.left.encoded = b"\x89PNG\r\n\x1a\n" + b"\0" * 40
        try:
            stub.LocalizePair(bad, timeout=60)
            fail("a corrupt PNG was accepted")
        except grpc.RpcError as e:
            if e.code() != grpc.StatusCode.INVALID_ARGUMENT or not e.details().startswith("target.left: "):
                fail("corrupt PNG: got %s %r" % (e.code(), e.details()))
        again = stub.LocalizePair(request, timeout=60)
        if list(again.T_target_source.matrix) != got:
            fail("the next good request differs")
        print("python_client_test: pose agrees with the local CLI to %.3g (inliers %d, model %s)" %
              (worst, response.inliers, response.model_version))
    finally:
        server.send_signal(signal.SIGTERM)
        try:
            rc = server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            server.kill()
            fail("the server did not stop on SIGTERM")
        log.close()
    if rc != 0:
        fail("the server exited with %d: %s" % (rc, open(os.path.join(work, "server.log")).read()))


if __name__ == "__main__":
    main()
