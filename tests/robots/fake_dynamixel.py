"""A protocol-level fake of Dynamixel X-series servos behind a pseudo-terminal.

The real dynamixel_sdk PortHandler opens the pty's slave side as a serial port, exactly like a
U2D2 adapter; a thread on the master side parses Protocol 2.0 instruction packets (CRC-16,
byte stuffing) and answers with status packets from per-motor control tables (X-series layout).
What it models, because our code depends on it:
- PING, READ, WRITE, SYNC READ, SYNC WRITE; broadcast ID 0xFE for SYNC WRITE.
- Present_Position = actual position + Homing_Offset (X-series); a Goal_Position write moves the
  motor there at once when torque is on; goals outside [Min, Max]_Position_Limit are refused
  (recorded in `refused_goals`) as the firmware does in position mode.
- EEPROM (address < 64) is only writable with torque off (status error: data access error).
- `unplug(motor_id)` makes a motor stop answering (cable or power lost).
"""

from __future__ import annotations

import contextlib
import os
import select
import struct
import sys
import threading
import time
import tty

HEADER = b"\xff\xff\xfd\x00"
BROADCAST = 0xFE
PING, READ, WRITE, STATUS, SYNC_READ, SYNC_WRITE = 0x01, 0x02, 0x03, 0x55, 0x82, 0x83
ERROR_DATA_RANGE, ERROR_ACCESS = 0x04, 0x07
TORQUE_ENABLE, GOAL_POSITION, PRESENT_POSITION, HOMING_OFFSET = 64, 116, 132, 20
MAX_LIMIT, MIN_LIMIT, EEPROM_END = 48, 52, 64
# The SDK waits 2 x LATENCY_TIMER + 2 ms for a reply (the FTDI adapter's 16 ms latency timer: 34
# ms). A real motor answers in microseconds; this fake answers once the OS schedules its thread or
# process, which on a loaded 2-core CI machine has taken longer than 34 ms (a CI run failed on
# one such reply at connect). While a fake is up, the SDK's timer is 100 ms (202 ms timeout): the
# slack covers scheduling, and a motor that does not answer (unplug) still times out quickly.
FAKE_LATENCY_TIMER_MS = 100


@contextlib.contextmanager
def _sdk_reply_slack():
    from dynamixel_sdk import port_handler

    saved = port_handler.LATENCY_TIMER
    port_handler.LATENCY_TIMER = FAKE_LATENCY_TIMER_MS
    try:
        yield
    finally:
        port_handler.LATENCY_TIMER = saved


def crc16(data: bytes) -> int:
    """Dynamixel Protocol 2.0 CRC (CRC-16, polynomial 0x8005, not reflected, initial 0)."""
    crc = 0
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert 0xFD after every FF FF FD inside instruction/parameters (not the header)."""
    out = bytearray()
    for byte in body:
        out.append(byte)
        if len(out) >= 3 and out[-3:] == b"\xff\xff\xfd":
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    out = bytearray()
    i = 0
    while i < len(body):
        out.append(body[i])
        if len(out) >= 3 and out[-3:] == b"\xff\xff\xfd" and i + 1 < len(body) and body[i + 1] == 0xFD:
            i += 1
        i += 1
    return bytes(out)


class FakeMotor:
    def __init__(self, motor_id: int, model_number: int, position: int = 2048) -> None:
        self.table = bytearray(256)
        struct.pack_into("<H", self.table, 0, model_number)
        self.table[6] = 48  # firmware
        self.table[7] = motor_id
        self.table[8] = 3  # 1 Mbps
        self.table[11] = 3  # position mode
        struct.pack_into("<i", self.table, MAX_LIMIT, 4095)
        struct.pack_into("<i", self.table, MIN_LIMIT, 0)
        self.actual = position  # encoder counts, before the homing offset
        self.connected = True

    def get(self, address: int, length: int) -> int:
        fmt = {1: "<B", 2: "<H", 4: "<i"}[length]
        return struct.unpack_from(fmt, self.table, address)[0]

    def read(self, address: int, length: int) -> bytes:
        self.table[PRESENT_POSITION : PRESENT_POSITION + 4] = struct.pack(
            "<i", self.actual + self.get(HOMING_OFFSET, 4)
        )
        return bytes(self.table[address : address + length])


class FakeDynamixelDevice:
    """Motors {id: model_number} on a pty; `port` is the path to give the bus."""

    def __init__(self, motors: dict[int, int]) -> None:
        self.motors = {i: FakeMotor(i, model) for i, model in motors.items()}
        self.refused_goals: list[tuple[int, int]] = []
        self.goal_writes: list[tuple[int, int]] = []
        self._lock = threading.Lock()
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line editing: a serial line
        os.set_blocking(self._master, False)  # a full line drops a reply instead of hanging the bus
        self.port = os.ttyname(self._slave)
        self._buffer = bytearray()
        self.next_reply_delay_s = 0.0  # one late reply (a slow scheduler), for the SDK-slack test
        # The SDK waits for a reply in a busy loop holding the GIL; a real motor answers in
        # microseconds, this thread only once it gets the GIL. A short switch interval keeps the
        # reply well inside the SDK's ~34 ms packet timeout.
        self._switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(1e-4)
        self._slack = contextlib.ExitStack()
        self._slack.enter_context(_sdk_reply_slack())
        self._running = True
        self._thread = threading.Thread(target=self._serve, daemon=True, name="fake-dynamixel")
        self._thread.start()

    # ------------------------------------------------------------------ test controls
    def unplug(self, motor_id: int) -> None:
        self.motors[motor_id].connected = False

    def set_actual(self, motor_id: int, counts: int) -> None:
        """Move a motor by hand (torque off), in encoder counts before the homing offset."""
        with self._lock:
            self.motors[motor_id].actual = counts

    def register(self, motor_id: int, address: int, length: int) -> int:
        with self._lock:
            self.motors[motor_id].read(address, length)
            return self.motors[motor_id].get(address, length)

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=2)
        os.close(self._master)
        os.close(self._slave)
        sys.setswitchinterval(self._switch_interval)
        self._slack.close()

    # ------------------------------------------------------------------ protocol
    def _serve(self) -> None:
        while self._running:
            ready, _, _ = select.select([self._master], [], [], 0.05)
            if not ready:
                continue
            try:
                self._buffer += os.read(self._master, 4096)
            except OSError:
                return
            for packet in self._packets():
                self._handle(*packet)

    def _packets(self):
        while True:
            start = self._buffer.find(HEADER)
            if start < 0 or len(self._buffer) < start + 7:
                return
            length = struct.unpack_from("<H", self._buffer, start + 5)[0]
            end = start + 7 + length
            if len(self._buffer) < end:
                return
            raw = bytes(self._buffer[start:end])
            del self._buffer[:end]
            if crc16(raw[:-2]) != struct.unpack_from("<H", raw, len(raw) - 2)[0]:
                continue  # corrupted: a real motor stays silent
            body = unstuff(raw[7:-2])
            yield raw[4], body[0], body[1:]

    def _reply(self, motor: FakeMotor, error: int = 0, params: bytes = b"") -> None:
        if not motor.connected:
            return
        if self.next_reply_delay_s:
            time.sleep(self.next_reply_delay_s)
            self.next_reply_delay_s = 0.0
        body = stuff(bytes([STATUS, error]) + params)
        packet = HEADER + bytes([motor.get(7, 1)]) + struct.pack("<H", len(body) + 2) + body
        with contextlib.suppress(BlockingIOError):  # nobody reads the line: lost, as on a real bus
            os.write(self._master, packet + struct.pack("<H", crc16(packet)))

    def _handle(self, motor_id: int, instruction: int, params: bytes) -> None:
        with self._lock:
            if instruction == PING and motor_id in self.motors:
                motor = self.motors[motor_id]
                self._reply(motor, params=motor.read(0, 2) + motor.read(6, 1))
            elif instruction == READ and motor_id in self.motors:
                address, length = struct.unpack_from("<HH", params)
                self._reply(self.motors[motor_id], params=self.motors[motor_id].read(address, length))
            elif instruction == WRITE and motor_id in self.motors:
                address = struct.unpack_from("<H", params)[0]
                error = self._write(self.motors[motor_id], address, params[2:])
                self._reply(self.motors[motor_id], error=error)
            elif instruction == SYNC_READ:
                address, length = struct.unpack_from("<HH", params)
                for i in params[4:]:
                    if i in self.motors:
                        self._reply(self.motors[i], params=self.motors[i].read(address, length))
            elif instruction == SYNC_WRITE:
                address, length = struct.unpack_from("<HH", params)
                data = params[4:]
                for k in range(0, len(data), length + 1):
                    i = data[k]
                    if i in self.motors and self.motors[i].connected:
                        self._write(self.motors[i], address, data[k + 1 : k + 1 + length])

    def _write(self, motor: FakeMotor, address: int, data: bytes) -> int:
        if not motor.connected:
            return 0
        if address < EEPROM_END and motor.get(TORQUE_ENABLE, 1):
            return ERROR_ACCESS
        if address == GOAL_POSITION:
            goal = struct.unpack("<i", data)[0]
            self.goal_writes.append((motor.get(7, 1), goal))
            if not motor.get(MIN_LIMIT, 4) <= goal <= motor.get(MAX_LIMIT, 4):
                self.refused_goals.append((motor.get(7, 1), goal))
                return ERROR_DATA_RANGE
            if motor.get(TORQUE_ENABLE, 1):
                motor.actual = goal - motor.get(HOMING_OFFSET, 4)
        motor.table[address : address + len(data)] = data
        return 0


def _serve_in_child(motors: dict[int, int], connection) -> None:
    device = FakeDynamixelDevice(motors)
    connection.send(device.port)
    connection.recv()  # until told to stop
    connection.send(list(device.refused_goals))
    device.close()


class FakeDynamixelProcess:
    """The same fake in a child process, for tests that also drive the Franka: the reply thread
    then never waits for the GIL of a process whose main thread busy-waits in the Dynamixel SDK.
    Only `port` and, after `close()`, `refused_goals` are visible from outside."""

    def __init__(self, motors: dict[int, int]) -> None:
        import multiprocessing

        context = multiprocessing.get_context("fork")  # before the robot connects: no driver threads yet
        self._connection, child = context.Pipe()
        self._process = context.Process(target=_serve_in_child, args=(motors, child), daemon=True)
        self._process.start()
        self.port: str = self._connection.recv()
        self.refused_goals: list[tuple[int, int]] = []
        self._slack = contextlib.ExitStack()
        self._slack.enter_context(_sdk_reply_slack())  # the SDK runs in this process

    def close(self) -> None:
        self._connection.send("stop")
        self.refused_goals = self._connection.recv()
        self._process.join(timeout=5)
        self._slack.close()
