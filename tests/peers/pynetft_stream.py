"""Peer test: pynetft (netft-cpp) streaming from `peghole emulate`'s Net F/T box.

Usage: pynetft_stream.py HOST HTTP_PORT [RDT_PORT]
Reads the HTTP configuration page, streams records, biases the sensor (0x0042) and streams
again. Prints one JSON object: the mean wrench before and after the bias, sample counts and
pynetft's health counters (lost, malformed, stalls). The Rust test checks the values.
"""

import json
import sys
import time

import pynetft


def collect(client, n, timeout_s):
    samples = []
    deadline = time.monotonic() + timeout_s
    for s in client.samples(timeout=0.5):
        samples.append(s)
        if len(samples) >= n or time.monotonic() > deadline:
            break
    return samples


def mean(samples):
    if not samples:
        return None
    return [sum(s.wrench[i] for s in samples) / len(samples) for i in range(6)]


def main() -> int:
    host = sys.argv[1]
    http_port = int(sys.argv[2])
    rdt_port = int(sys.argv[3]) if len(sys.argv) > 3 else 49152
    config = pynetft.Config(sensor_host=host, rdt_port=rdt_port, http_port=http_port)
    client = pynetft.Client(config)
    client.start()
    if not client.wait_for_first_sample(3.0):
        print(f"no sample within 3 s; health: {client.health()}", file=sys.stderr)
        return 1
    before = collect(client, 100, 3.0)
    client.bias()
    time.sleep(0.1)
    after = collect(client, 100, 3.0)
    # Skip records that may predate the bias.
    after = after[20:]
    h = client.health()
    client.stop()
    out = {
        "before": mean(before),
        "after": mean(after),
        "n_before": len(before),
        "n_after": len(after),
        "force_unit": before[0].force_unit.value if before else None,
        "product": h.sensor_configuration.product_name if h.sensor_configuration else None,
        "lost": h.lost_count,
        "malformed": h.malformed_count,
        "ft_stalls": h.ft_stall_count,
        "ft_backward": h.ft_backward_count,
        "device_errors": h.device_error_count,
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
