"""TORCS SCR protocol server: existing SCR clients (snakeoil, the SCR C++/Java clients, gym_torcs)
drive dirl cars unmodified.

    python -m dirl.scr --track g-track-1.xml --port 3001 [--cars 1] [--vision] [--realtime]
                       [--laps N] [--max-steps N] [--auto-gear] [--host 127.0.0.1]

One UDP port per car (``port``, ``port + 1``, ...), each car its own ``dirl.VecEnv(num_envs=1)``
with the range-finder angles of its client's handshake. The wire format, the sizes and the
differences from TORCS are in docs/scr.md. From Python::

    server = dirl.scr.serve(track, port=0)      # port 0: free ports, see server.ports
    server.start()                              # runs in a daemon thread
    ...                                          # clients drive
    server.stop()
"""

from __future__ import annotations

import argparse
import logging
import math
import re
import select
import signal
import socket
import threading
import time
from dataclasses import dataclass
from os import PathLike
from typing import Any

import numpy as np

log = logging.getLogger("dirl.scr")

DEFAULT_PORT = 3001
DEFAULT_HOST = "127.0.0.1"
#: SCR's default range finders: -90..90 degrees, 10 apart (used when `init` carries no angles).
DEFAULT_ANGLES = [float(a) for a in range(-90, 91, 10)]
#: receive buffer of the SCR clients (snakeoil: ``data_size = 2**17``; the C++ client: UDP_MSGLEN)
CLIENT_BUFFER = 131072
#: datagrams from clients longer than this are dropped (an action or init is < 300 bytes).
MAX_DATAGRAM = 4096
TICK_S = 0.02
#: --realtime: how long the server waits for an action before repeating the last one (TORCS: 10 ms).
REALTIME_WAIT_S = 0.010
FUEL = 94.0  # reported constant: dirl has no fuel model
IMAGE_SIZE = (64, 64)

IDENTIFIED = b"***identified***"
RESTART = b"***restart***"
SHUTDOWN = b"***shutdown***"

_LUT = [str(i).encode() for i in range(256)]
_NO_FOCUS = b"(focus -1 -1 -1 -1 -1)"
_OPPONENTS = b"(opponents " + b" ".join([b"200"] * 36) + b")"
_RACEPOS = b"(racePos 1)"
_INIT_RE = re.compile(r"^\s*([^()\s]*)\s*\(\s*init((?:\s+[^()\s]+)*)\s*\)\s*$")
_FIELD_RE = re.compile(r"\(\s*([A-Za-z_][A-Za-z0-9_]*)((?:\s+[^()\s]+)*)\s*\)")
_ACTION_FIELDS = ("accel", "brake", "clutch", "gear", "steer", "focus", "meta")


def _num(v: float) -> bytes:
    """A number with 9 significant digits: every float32 sensor value round-trips exactly
    (TORCS writes 6; clients parse either with atof/float)."""
    return b"%.9g" % v


class ProtocolError(ValueError):
    """A client message that cannot be used (logged and ignored by the server)."""


def parse_init(text: str) -> tuple[str, list[float]] | None:
    """`ID(init a1 .. a19)` -> (id, angles); None if `text` is not an init message.

    No angles: SCR's defaults (-90..90 by 10). Otherwise exactly 19 finite angles in [-90, 90]
    (any order), else ProtocolError."""
    m = _INIT_RE.match(text)
    if m is None:
        return None
    ident, rest = m.group(1), m.group(2).split()
    if not rest:
        return ident, list(DEFAULT_ANGLES)
    try:
        angles = [float(a) for a in rest]
    except ValueError as e:
        raise ProtocolError(f"init: angles must be numbers ({e})") from None
    if len(angles) != 19:
        raise ProtocolError(f"init: 19 range-finder angles expected, got {len(angles)}")
    bad = [a for a in angles if not (math.isfinite(a) and -90.0 <= a <= 90.0)]
    if bad:
        raise ProtocolError(f"init: angles must lie in [-90, 90] degrees, got {bad[0]}")
    return ident, angles


def parse_action(text: str) -> tuple[dict[str, Any], list[str]]:
    """`(accel x)(brake x)(clutch x)(gear n)(steer x)(focus ...)(meta n)` -> (fields, problems).

    Fields may come in any order and any may be missing; values are clipped to their ranges
    (steer [-1, 1], accel/brake/clutch [0, 1]); bad or unknown fields are left out and
    described in `problems`."""
    fields: dict[str, Any] = {}
    problems: list[str] = []
    pos = 0
    for m in _FIELD_RE.finditer(text):
        gap = text[pos : m.start()].strip()
        if gap:
            problems.append(f"unexpected text {gap[:40]!r}")
        pos = m.end()
        name, vals = m.group(1), m.group(2).split()
        if name not in _ACTION_FIELDS:
            problems.append(f"unknown field {name!r}")
            continue
        try:
            nums = [float(v) for v in vals]
        except ValueError:
            problems.append(f"{name}: not a number in {' '.join(vals)[:40]!r}")
            continue
        if not nums or not all(math.isfinite(v) for v in nums):
            problems.append(f"{name}: needs finite numbers, got {' '.join(vals)[:40]!r}")
            continue
        if name == "focus":
            fields[name] = nums
            continue
        if len(nums) != 1:
            problems.append(f"{name}: one value expected, got {len(nums)}")
            continue
        v = nums[0]
        if name == "gear":
            if v != int(v) or not -1 <= v <= 6:
                problems.append(f"gear must be an integer in -1..6, got {v:g}")
                continue
            fields[name] = int(v)
        elif name == "meta":
            fields[name] = int(v != 0)
        elif name == "steer":
            fields[name] = min(max(v, -1.0), 1.0)
        else:
            fields[name] = min(max(v, 0.0), 1.0)
    tail = text[pos:].strip()
    if tail:
        problems.append(f"unexpected text {tail[:40]!r}")
    return fields, problems


def encode_image(image_chw: np.ndarray) -> bytes:
    """obs["image"][i] (3, H, W) uint8, top row first -> `(img ...)`: pixel-interleaved r g b,
    rows from the bottom of the image to the top (OpenGL read-back order, as vtorcs sends)."""
    hwc = np.ascontiguousarray(image_chw.transpose(1, 2, 0)[::-1])
    return b"(img " + b" ".join([_LUT[v] for v in hwc.tobytes()]) + b")"


def decode_image(values: Any, size: tuple[int, int] = IMAGE_SIZE) -> np.ndarray:
    """The inverse of `encode_image`: the img values -> (3, H, W) uint8, top row first."""
    h, w = size
    a = np.asarray(values, dtype=np.float64).round().astype(np.uint8).reshape(h, w, 3)
    return np.ascontiguousarray(a[::-1].transpose(2, 0, 1))


@dataclass
class LapRecord:
    car: int
    lap: int
    time: float  # s
    avg_speed: float  # km/h


@dataclass
class _Race:
    """What the server adds to a car's VecEnv episode: TORCS races on through a crash or an
    excursion, dirl ends the episode, so the server respawns the car and keeps the totals."""

    ticks: int = 0
    dist_offset: float = 0.0
    damage_offset: float = 0.0
    laps: int = 0
    lap_start: float = 0.0
    last_lap: float = 0.0
    respawns: int = 0
    respawn_pending: bool = False


class _Car:
    """One car: a UDP socket, its client's state and its VecEnv.

    The car belongs to the client whose `init` it accepted (`client`, an address) until that
    client is silent for `client_timeout`, sends `meta 1` or the race ends; meanwhile an `init`
    from any other address is refused (logged, counted in `refused`, not answered), as TORCS's
    scr_server only listens for a handshake between races."""

    def __init__(self, server: ScrServer, index: int, sock: socket.socket):
        self.server, self.index, self.sock = server, index, sock
        self.port = sock.getsockname()[1]
        self.env = None
        self.names: dict[str, int] = {}
        self.client: tuple | None = None
        self.client_id = ""
        self.angles: list[float] = []
        self.last_heard = 0.0
        self.action = np.zeros((1, 3), np.float32)  # steer, throttle, brake
        self.gear: int | None = None  # None: automatic box until the client names a gear
        self.race = _Race()
        self.obs = None
        self.finished = False
        self.warnings = 0
        self.handshakes = 0
        self.refused = 0  # handshakes from other addresses while the car had a client
        self.ticks_total = 0

    # ---------------------------------------------------------------- logging
    def warn(self, msg: str, *args) -> None:
        self.warnings += 1
        if self.warnings <= 20 or self.warnings % 1000 == 0:
            log.warning("car %d (port %d): " + msg, self.index, self.port, *args)

    # ---------------------------------------------------------------- network
    def recv(self, timeout: float) -> tuple[str, tuple] | None:
        """One usable datagram (text, address) or None on timeout; drops oversized/binary ones."""
        r, _, _ = select.select([self.sock], [], [], max(timeout, 0.0))
        if not r:
            return None
        try:
            data, addr = self.sock.recvfrom(65536)
        except OSError as e:  # e.g. ICMP port unreachable from a vanished client
            self.warn("receive failed: %s", e)
            return None
        if len(data) > MAX_DATAGRAM:
            self.warn(
                "dropped a %d-byte datagram from %s (limit %d)", len(data), addr, MAX_DATAGRAM
            )
            return None
        data = data.rstrip(b"\0")
        try:
            text = data.decode("ascii")
        except UnicodeDecodeError:
            self.warn("dropped a binary datagram from %s", addr)
            return None
        if any(c < 32 and c not in (9, 10, 13) for c in data):
            self.warn("dropped a datagram with control bytes from %s", addr)
            return None
        return text, addr

    def send(self, payload: bytes) -> None:
        if self.client is None:
            return
        try:
            self.sock.sendto(payload + b"\0", self.client)  # TORCS sends the C string's NUL too
        except OSError as e:
            self.warn("send failed: %s", e)

    # ---------------------------------------------------------------- race
    def handshake(self, ident: str, angles: list[float], addr: tuple) -> None:
        import dirl

        srv = self.server
        self.env = dirl.VecEnv(
            srv.track,
            num_envs=1,
            seed=srv.seed + self.index,
            reward="eq7",
            max_steps=2**31 - 1,
            random_start=False,
            range_finder_angles=angles,
            image=srv.vision,
            image_size=IMAGE_SIZE,
            stall_time=0.0,  # TORCS leaves restarts to the client
        )
        self.names = {n: i for i, n in enumerate(self.env.sensor_names)}
        self.obs, _ = self.env.reset(seed=srv.seed + self.index)
        self.client, self.client_id, self.angles = addr, ident, angles
        self.action = np.zeros((1, 3), np.float32)
        self.gear = None
        self.race = _Race()
        self.handshakes += 1
        self.last_heard = time.monotonic()
        log.info(
            "car %d (port %d): client %r identified from %s:%d",
            self.index,
            self.port,
            ident,
            *addr[:2],
        )
        self.send(IDENTIFIED)
        self.send(self.message())

    def silent(self) -> bool:
        """True when the connected client has said nothing for longer than client_timeout."""
        return time.monotonic() - self.last_heard > self.server.client_timeout

    def disconnect(self, why: str) -> None:
        if self.client is not None:
            log.info(
                "car %d (port %d): %s; waiting for a new handshake", self.index, self.port, why
            )
        self.client, self.env, self.obs = None, None, None

    def apply(self, fields: dict[str, Any]) -> None:
        a = self.action[0]
        if "steer" in fields:
            a[0] = fields["steer"]
        if "accel" in fields:
            a[1] = fields["accel"]
        if "brake" in fields:
            a[2] = fields["brake"]
        if "gear" in fields:
            self.gear = fields["gear"]

    def tick(self) -> None:
        """Steps the car once with the current action; sends the state, or the race's end."""
        srv, race, env = self.server, self.race, self.env
        s = self.obs["sensors"][0]
        if (
            race.respawn_pending
        ):  # the previous step ended dirl's episode: put the car back on the road
            race.dist_offset += float(s[self.names["distRaced"]])
            race.damage_offset += float(s[self.names["damage"]])
            env.place(0, float(s[self.names["distFromStart"]]), 0.0, 0.0, 0.0)
            race.respawn_pending = False
            race.respawns += 1
        gears = None if (srv.auto_gear or self.gear is None) else [self.gear]
        self.obs, _, term, trunc, _info = env.step(self.action, gears=gears)
        race.ticks += 1
        self.ticks_total += 1
        if term[0] or trunc[0]:
            race.respawn_pending = True
        laps = int(self.dist_raced() // srv.length)
        now = race.ticks * TICK_S
        while laps > race.laps:
            race.laps += 1
            race.last_lap = now - race.lap_start
            race.lap_start = now
            rec = LapRecord(self.index, race.laps, race.last_lap, srv.length / race.last_lap * 3.6)
            srv.lap_records.append(rec)
            log.info(
                "car %d: lap %d in %.2f s (average %.1f km/h)",
                rec.car,
                rec.lap,
                rec.time,
                rec.avg_speed,
            )
            if srv.on_lap is not None:
                srv.on_lap(rec)
        if (srv.laps is not None and race.laps >= srv.laps) or (
            srv.max_steps is not None and race.ticks >= srv.max_steps
        ):
            log.info(
                "car %d (port %d): race over after %d ticks, %d laps",
                self.index,
                self.port,
                race.ticks,
                race.laps,
            )
            self.send(SHUTDOWN)
            self.finished = True
            self.client = None
            return
        self.send(self.message())

    def dist_raced(self) -> float:
        return self.race.dist_offset + float(self.obs["sensors"][0][self.names["distRaced"]])

    def message(self) -> bytes:
        """The state as `(name v ...)(...)...`, SCR's sensors in SCR's order."""
        s = self.obs["sensors"][0].tolist()
        n, race = self.names, self.race
        t = race.ticks * TICK_S
        track = b" ".join([_num(s[n[f"track_{i}"]]) for i in range(19)])
        spin = b" ".join([_num(s[n[f"wheelSpinVel_{i}"]]) for i in range(4)])
        parts = [
            b"(angle %s)" % _num(s[n["angle"]]),
            b"(curLapTime %s)" % _num(t - race.lap_start),
            b"(damage %s)" % _num(race.damage_offset + s[n["damage"]]),
            b"(distFromStart %s)" % _num(s[n["distFromStart"]]),
            b"(distRaced %s)" % _num(self.dist_raced()),
            _NO_FOCUS,
            b"(fuel %s)" % _num(FUEL),
            b"(gear %d)" % round(s[n["gear"]]),
            b"(lastLapTime %s)" % _num(race.last_lap),
            _OPPONENTS,
            _RACEPOS,
            b"(rpm %s)" % _num(s[n["rpm"]]),
            b"(speedX %s)" % _num(s[n["speedX"]]),
            b"(speedY %s)" % _num(s[n["speedY"]]),
            b"(speedZ %s)" % _num(s[n["speedZ"]]),
            b"(track %s)" % track,
            b"(trackPos %s)" % _num(s[n["trackPos"]]),
            b"(wheelSpinVel %s)" % spin,
            b"(z %s)" % _num(s[n["z"]]),
        ]
        if self.server.vision:
            parts.append(encode_image(self.obs["image"][0]))
        msg = b"".join(parts)
        if len(msg) + 1 > CLIENT_BUFFER:  # cannot happen at 64x64 (< 52 KB); guards future sizes
            raise RuntimeError(
                f"SCR message of {len(msg) + 1} bytes exceeds the clients' {CLIENT_BUFFER}-byte buffer"
            )
        return msg

    # ---------------------------------------------------------------- main loop
    def handle(self, text: str, addr: tuple) -> bool:
        """Handles one datagram; returns True when it was an action of the connected client."""
        try:
            init = parse_init(text)
        except ProtocolError as e:
            self.warn("bad handshake from %s: %s", addr, e)
            return False
        if init is not None:
            if self.client is not None and addr != self.client:
                if not self.silent():
                    self.refused += 1
                    self.warn(
                        "refused a handshake from %s:%d: the car is driven by %s:%d",
                        *addr[:2],
                        *self.client[:2],
                    )
                    return False
                self.disconnect(f"client silent for {self.server.client_timeout:g} s")
            try:
                self.handshake(init[0], init[1], addr)
            except (ValueError, TypeError, RuntimeError) as e:  # the VecEnv refused the setup
                self.warn("handshake from %s failed: %s", addr, e)
                self.disconnect("handshake failed")
            return False
        if self.client is None or addr != self.client:
            self.warn("ignored %r from %s: no handshake", text[:60], addr)
            return False
        self.last_heard = time.monotonic()
        fields, problems = parse_action(text)
        for p in problems:
            self.warn("message %r: %s", text[:80], p)
        if not fields:
            return False
        self.apply(fields)
        if fields.get("meta") == 1:
            log.info("car %d (port %d): client asked for a restart", self.index, self.port)
            self.send(RESTART)
            self.disconnect("race restarted")
            return False
        return True

    def run(self) -> None:
        srv = self.server
        stop = srv._stop
        while not stop.is_set() and not self.finished:
            if self.client is None:
                got = self.recv(0.1)
                if got is not None:
                    self.handle(*got)
                continue
            if srv.realtime:
                deadline = time.monotonic() + REALTIME_WAIT_S
                acted = False
                while not acted and self.client is not None:
                    got = self.recv(deadline - time.monotonic())
                    if got is None:
                        break
                    acted = self.handle(*got)
                if self.client is None:
                    continue
                if self.silent():
                    self.disconnect(f"client silent for {srv.client_timeout:g} s")
                    continue
                self.tick()  # with the new action, or the last one repeated
            else:
                got = self.recv(min(0.1, srv.client_timeout))
                if got is not None and self.handle(*got) and self.client is not None:
                    self.tick()
                elif self.client is not None and self.silent():
                    # checked after other addresses' datagrams too: they must not keep the car
                    self.disconnect(f"client silent for {srv.client_timeout:g} s")


class ScrServer:
    """The SCR server: `cars` UDP ports, one car each. `run()` blocks until every car's race is
    over (--laps / --max-steps) or `stop()`; `start()` runs it in a daemon thread."""

    def __init__(
        self,
        track: str | PathLike[str] | Any,
        port: int = DEFAULT_PORT,
        cars: int = 1,
        host: str = DEFAULT_HOST,
        vision: bool = False,
        realtime: bool = False,
        laps: int | None = None,
        max_steps: int | None = None,
        auto_gear: bool = False,
        client_timeout: float = 10.0,
        seed: int = 0,
        on_lap=None,
    ):
        import dirl

        if cars < 1:
            raise ValueError(f"cars must be >= 1, got {cars}")
        if laps is not None and laps < 1:
            raise ValueError(f"laps must be >= 1, got {laps}")
        if max_steps is not None and max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        if not client_timeout > 0:
            raise ValueError(f"client_timeout must be > 0 s, got {client_timeout}")
        if not 0 <= port <= 65535 or (port and port + cars - 1 > 65535):
            raise ValueError(f"ports {port}..{port + cars - 1} out of range")
        self.track = track if isinstance(track, dirl.Track) else dirl.load_track(track)
        self.length = float(self.track.length)
        self.host, self.vision, self.realtime = host, vision, realtime
        self.laps, self.max_steps, self.auto_gear = laps, max_steps, auto_gear
        self.client_timeout, self.seed, self.on_lap = client_timeout, seed, on_lap
        self.lap_records: list[LapRecord] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.cars: list[_Car] = []
        try:
            for i in range(cars):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                s.bind((host, port + i if port else 0))
                self.cars.append(_Car(self, i, s))
        except OSError:
            self.close()
            raise

    @property
    def ports(self) -> list[int]:
        return [c.port for c in self.cars]

    def run(self) -> None:
        for c in self.cars:
            log.info("car %d: listening on udp://%s:%d", c.index, self.host, c.port)
        threads = [
            threading.Thread(
                target=self._run_car, args=(c,), name=f"scr-car-{c.index}", daemon=True
            )
            for c in self.cars[1:]
        ]
        for t in threads:
            t.start()
        try:
            self._run_car(self.cars[0])
            for t in threads:
                while t.is_alive():
                    t.join(0.1)
        finally:
            self._stop.set()
            for t in threads:
                t.join()
            self.close()

    def _run_car(self, car: _Car) -> None:
        try:
            car.run()
        except Exception:
            log.exception("car %d (port %d): server error", car.index, car.port)
            self._stop.set()
            raise

    def start(self) -> ScrServer:
        self._thread = threading.Thread(target=self.run, name="scr-server", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)

    def join(self, timeout: float | None = None) -> bool:
        """Waits for the server thread; True when it has ended."""
        if self._thread is None:
            return True
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def close(self) -> None:
        for c in self.cars:
            c.sock.close()

    def __enter__(self) -> ScrServer:  # noqa: PYI034
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def serve(track: str | PathLike[str] | Any, port: int = DEFAULT_PORT, **kwargs) -> ScrServer:
    """Builds an `ScrServer` (sockets bound, nothing running yet): call `.run()` or `.start()`."""
    return ScrServer(track, port=port, **kwargs)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m dirl.scr", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--track",
        default=None,
        help="built-in name, installed TORCS name or track XML path (default: dirl.DEFAULT_TRACK)",
    )
    p.add_argument(
        "--port",
        type=int,
        default=DEFAULT_PORT,
        help="UDP port of the first car (more cars: port+1, ...)",
    )
    p.add_argument("--host", default=DEFAULT_HOST, help="address to listen on (default 127.0.0.1)")
    p.add_argument("--cars", type=int, default=1)
    p.add_argument("--vision", action="store_true", help="send the 64x64 RGB image as (img ...)")
    p.add_argument(
        "--realtime",
        action="store_true",
        help="wait at most 10 ms for an action, then repeat the last (TORCS)",
    )
    p.add_argument("--laps", type=int, default=None, help="end the race after N laps")
    p.add_argument(
        "--max-steps", type=int, default=None, help="end the race after N ticks (20 ms each)"
    )
    p.add_argument(
        "--auto-gear", action="store_true", help="automatic gearbox; ignore the clients' gear"
    )
    p.add_argument(
        "--client-timeout", type=float, default=10.0, help="s of silence before a client is dropped"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--verbose", "-v", action="store_true")
    a = p.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if a.verbose else logging.INFO,
        format="%(asctime)s %(message)s",
        datefmt="%H:%M:%S",
    )
    import dirl

    try:
        server = serve(
            a.track or dirl.DEFAULT_TRACK,
            port=a.port,
            cars=a.cars,
            host=a.host,
            vision=a.vision,
            realtime=a.realtime,
            laps=a.laps,
            max_steps=a.max_steps,
            auto_gear=a.auto_gear,
            client_timeout=a.client_timeout,
            seed=a.seed,
        )
    except (OSError, ValueError, dirl.TrackError) as e:
        p.error(str(e))
    print(
        f"dirl SCR server: track {server.track.name} "
        f"({server.length:.1f} m), {a.cars} car(s) on udp://{a.host}:{','.join(map(str, server.ports))}"
        f"{' with vision' if a.vision else ''}, {'realtime' if a.realtime else 'lockstep'}",
        flush=True,
    )
    server.start()
    try:
        while not server.join(0.2):
            pass
    except KeyboardInterrupt:
        print("stopping", flush=True)
        server.stop()
    return 0


def _sigterm(*_):
    raise KeyboardInterrupt


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, _sigterm)
    # Python leaves SIGINT ignored when it starts ignored (e.g. a background job of a
    # non-interactive shell); Ctrl-C must stop the server whatever started it.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    raise SystemExit(main())
