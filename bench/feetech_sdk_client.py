#!/usr/bin/env python3
"""The Feetech emulator against a client not written here: Feetech's own Python SDK.

Starts `hips mock-servo --protocol feetech` on a pty, then drives it with scservo_sdk
(PyPI `feetech-servo-sdk`): ping (which reads the model number at address 3), 1- and 2-byte
reads and writes, an EEPROM write under the Lock register, a sync write of goals, and a sync
read (STS only) of present positions while the servos move. For the SCS0009 the SDK runs in
big-endian mode (PacketHandler(1)) and reads servo by servo. Prints one JSON line per model
and exits non-zero when a check fails.

    pip install feetech-servo-sdk
    cargo build -p hips-bin
    python3 bench/feetech_sdk_client.py --hips target/debug/hips
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from scservo_sdk import (COMM_SUCCESS, GroupSyncRead, GroupSyncWrite, PacketHandler,
                         PortHandler, SCS_HIBYTE, SCS_LOBYTE, SCS_TOHOST)

IDS = [1, 2, 3]


def run_model(hips, model, end, model_number, sync_read):
    link = os.path.join(tempfile.mkdtemp(), "ttyFT")
    server = subprocess.Popen(
        [hips, "mock-servo", "--protocol", "feetech", "--model", model,
         "--ids", ",".join(map(str, IDS)), "--link", link, "--baud", "1000000"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    checks = {}
    try:
        deadline = time.time() + 10
        while not os.path.exists(link):
            if time.time() > deadline or server.poll() is not None:
                raise RuntimeError("hips mock-servo did not start: " + (server.stdout.read() or ""))
            time.sleep(0.05)
        port = PortHandler(link)
        assert port.openPort() and port.setBaudRate(1000000)
        ph = PacketHandler(end)

        found = {}
        for i in IDS:
            number, result, error = ph.ping(port, i)
            found[i] = (number, result, error)
        checks["ping_model_number"] = all(
            r == COMM_SUCCESS and e == 0 and n == model_number for n, r, e in found.values())
        _, result, _ = ph.ping(port, 9)
        checks["absent_id_times_out"] = result != COMM_SUCCESS

        # EEPROM under Lock: unlock, write the min position limit, lock, read back.
        lock = 55 if model == "sts3215" else 48
        ph.write1ByteTxRx(port, 2, lock, 0)
        ph.write2ByteTxRx(port, 2, 9, 100)
        ph.write1ByteTxRx(port, 2, lock, 1)
        value, result, _ = ph.read2ByteTxRx(port, 2, 9)
        checks["eeprom_write_under_lock"] = result == COMM_SUCCESS and value == 100

        mid = 2048 if model == "sts3215" else 512
        goals = {1: mid + 300, 2: mid - 200, 3: mid + 50}
        for i in IDS:
            ph.write1ByteTxRx(port, i, 40, 1)  # torque on
            ph.write2ByteTxRx(port, i, 46, 2000 if model == "sts3215" else 500)  # goal speed
        sw = GroupSyncWrite(port, ph, 42, 2)
        for i, g in goals.items():
            sw.addParam(i, [SCS_LOBYTE(g), SCS_HIBYTE(g)])
        checks["sync_write_sent"] = sw.txPacket() == COMM_SUCCESS

        positions = {}
        time.sleep(1.0)  # 300 counts at 500 counts/s (SCS) or 2000 (STS)
        if sync_read:
            sr = GroupSyncRead(port, ph, 56, 2)
            for i in IDS:
                sr.addParam(i)
            checks["sync_read"] = sr.txRxPacket() == COMM_SUCCESS
            for i in IDS:
                positions[i] = SCS_TOHOST(sr.getData(i, 56, 2), 15)
        else:
            for i in IDS:
                v, result, _ = ph.read2ByteTxRx(port, i, 56)
                positions[i] = SCS_TOHOST(v, 15) if result == COMM_SUCCESS else None
        checks["arrived_at_sync_written_goals"] = all(
            positions[i] is not None and abs(positions[i] - g) <= 1 for i, g in goals.items())
        moving, result, _ = ph.read1ByteTxRx(port, 1, 66)
        checks["moving_flag_clear"] = result == COMM_SUCCESS and moving == 0
        port.closePort()
    finally:
        server.terminate()
        try:
            server.wait(timeout=5)
        except subprocess.TimeoutExpired:
            server.kill()
    return {"model": model, "client": "scservo_sdk (feetech-servo-sdk)",
            "positions": positions, "checks": checks, "ok": all(checks.values())}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hips", default="target/debug/hips", help="path of the hips binary")
    args = ap.parse_args()
    ok = True
    for model, end, number, sync in [("sts3215", 0, 777, True), ("scs0009", 1, 1284, False)]:
        result = run_model(args.hips, model, end, number, sync)
        print(json.dumps(result))
        ok &= result["ok"]
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
