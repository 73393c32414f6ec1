#!/usr/bin/python3
"""grpc.health.v1 Check from outside a container, with Debian's python3-grpcio alone.

The deploy checks use it to ask a server started in a chroot or by the Slurm script what
Kubernetes' native gRPC probe asks. The request and the answer are encoded by hand (two
protobuf fields), so no generated stubs are needed:
  HealthCheckRequest  { string service = 1; }
  HealthCheckResponse { ServingStatus status = 1; }  UNKNOWN 0, SERVING 1, NOT_SERVING 2

  grpc_health.py HOST:PORT [--service NAME] [--wait SECONDS] [--expect SERVING]
Exit 0 when the status is the expected one (within --wait), 1 otherwise; prints the status.
"""
import argparse
import sys
import time

import grpc

NAMES = {0: "UNKNOWN", 1: "SERVING", 2: "NOT_SERVING", 3: "SERVICE_UNKNOWN"}


def encode_request(service):
    raw = service.encode()
    if len(raw) > 127:
        raise ValueError("service name too long for this encoder")
    return (b"\x0a" + bytes([len(raw)]) + raw) if raw else b""


def decode_status(data):
    # Field 1, varint (tag 0x08); an empty message is status 0 (UNKNOWN).
    i = 0
    while i < len(data):
        tag = data[i]
        i += 1
        if tag == 0x08:
            return data[i]
        raise ValueError(f"unexpected field tag {tag:#x} in HealthCheckResponse")
    return 0


def check(address, service, timeout=2.0):
    with grpc.insecure_channel(address) as channel:
        call = channel.unary_unary("/grpc.health.v1.Health/Check",
                                   request_serializer=lambda b: b,
                                   response_deserializer=lambda b: b)
        return decode_status(call(encode_request(service), timeout=timeout))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("address")
    ap.add_argument("--service", default="")
    ap.add_argument("--wait", type=float, default=0)
    ap.add_argument("--expect", default="SERVING")
    a = ap.parse_args()
    deadline = time.time() + a.wait
    last = "no answer"
    while True:
        try:
            last = NAMES.get(check(a.address, a.service), "?")
            if last == a.expect:
                print(f"{a.address} {a.service or '(overall)'}: {last}")
                return 0
        except grpc.RpcError as e:
            last = f"{e.code().name}: {e.details()}"
        if time.time() >= deadline:
            print(f"{a.address} {a.service or '(overall)'}: {last} (expected {a.expect})",
                  file=sys.stderr)
            return 1
        time.sleep(0.2)


if __name__ == "__main__":
    sys.exit(main())
