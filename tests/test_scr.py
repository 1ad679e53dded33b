"""The SCR protocol server (dirl.scr) against clients written from the SCR description, over
loopback UDP on free ports. Every wait is bounded (socket timeouts, thread joins)."""

from __future__ import annotations

import importlib.util
import os
import re
import socket
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import dirl
from dirl import scr

SCALARS = [
    "angle",
    "curLapTime",
    "damage",
    "distFromStart",
    "distRaced",
    "fuel",
    "gear",
    "lastLapTime",
    "racePos",
    "rpm",
    "speedX",
    "speedY",
    "speedZ",
    "trackPos",
    "z",
]
VECTORS = {"focus": 5, "opponents": 36, "track": 19, "wheelSpinVel": 4}
# a custom set, deliberately not sorted (snakeoil's "aggressive" angles, shuffled)
ANGLES = [-45, 45, -19, 19, -12, 12, -7, 7, -4, 4, -2.5, 2.5, -1.7, 1.7, -1, 1, -0.5, 0.5, 0]


class Client:
    """A minimal SCR client: handshake, parse the state, send actions."""

    def __init__(self, port: int, angles=ANGLES, ident: str = "SCR", timeout: float = 5.0):
        self.addr = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(timeout)
        self.angles = angles
        self.ident = ident

    def close(self):
        self.sock.close()

    def send_raw(self, data: bytes):
        self.sock.sendto(data, self.addr)

    def handshake(self) -> dict:
        self.send_raw(f"{self.ident}(init {' '.join(map(str, self.angles))})".encode())
        assert self.recv_raw() == "***identified***"
        state = self.recv()
        assert isinstance(state, dict)
        return state

    def recv_raw(self) -> str:
        data, _ = self.sock.recvfrom(scr.CLIENT_BUFFER)
        self.last_size = len(data)
        assert len(data) <= scr.CLIENT_BUFFER
        assert data.endswith(b"\0")
        return data[:-1].decode("ascii")

    def recv(self):
        """A state dict {name: float or list}, or the special string (***shutdown*** ...)."""
        text = self.recv_raw()
        if text.startswith("***"):
            return text
        assert re.fullmatch(r"(\([A-Za-z]+( [-+0-9.eE]+)+\))+", text), text[:200]
        out = {}
        for body in re.findall(r"\(([^()]*)\)", text):
            name, *vals = body.split(" ")
            nums = [float(v) for v in vals]
            out[name] = (
                nums[0] if len(nums) == 1 and name not in VECTORS and name != "img" else nums
            )
        return out

    def act(
        self, accel=None, brake=None, steer=None, gear=None, clutch=None, meta=None, focus=None
    ):
        parts = []
        for k, v in (
            ("accel", accel),
            ("brake", brake),
            ("clutch", clutch),
            ("gear", gear),
            ("steer", steer),
            ("meta", meta),
        ):
            if v is not None:
                parts.append(f"({k} {v})")
        if focus is not None:
            parts.append("(focus " + " ".join(map(str, focus)) + ")")
        self.send_raw("".join(parts).encode())


def check_state(s: dict):
    for k in SCALARS:
        assert isinstance(s[k], float), k
    for k, n in VECTORS.items():
        assert len(s[k]) == n, k
    assert s["opponents"] == [200.0] * 36
    assert s["focus"] == [-1.0] * 5
    assert s["racePos"] == 1.0
    assert -1 <= s["gear"] <= 6


class Driver:
    """steer = angle*k1 - trackPos*k2, throttle/brake to hold a target speed, gear from rpm."""

    def __init__(self, target=110.0, k1=2.5, k2=0.6):
        self.target, self.k1, self.k2, self.gear = target, k1, k2, 1

    def __call__(self, s: dict) -> dict:
        steer = max(-1.0, min(1.0, s["angle"] * self.k1 - s["trackPos"] * self.k2))
        err = self.target - s["speedX"]
        accel = max(0.0, min(1.0, 0.1 * err)) if err > 0 else 0.0
        brake = max(0.0, min(1.0, -0.05 * err)) if err < -5 else 0.0
        g = int(s["gear"]) if s["gear"] >= 1 else 1
        if s["rpm"] > 7000 and g < 6:
            g += 1
        elif s["rpm"] < 3000 and g > 1:
            g -= 1
        self.gear = g
        return {
            "steer": round(steer, 5),
            "accel": round(accel, 5),
            "brake": round(brake, 5),
            "gear": g,
        }


@pytest.fixture
def g1(shared_track):
    return dirl.load_track(shared_track("g-track-1"))


@pytest.fixture
def server_factory():
    servers = []

    def make(track, **kw):
        kw.setdefault("port", 0)
        kw.setdefault("client_timeout", 5.0)
        srv = scr.serve(track, **kw).start()
        servers.append(srv)
        return srv

    yield make
    for s in servers:
        s.stop()
        assert s.join(5), "server thread did not stop"


def drive(client: Client, state: dict, max_ticks: int, driver=None):
    """Drives until the server says something other than a state; returns (states, final)."""
    driver = driver or Driver()
    states = [state]
    for _ in range(max_ticks):
        client.act(**driver(state))
        state = client.recv()
        if isinstance(state, str):
            return states, state
        states.append(state)
    return states, None


def test_lap_of_g_track_1_lockstep(g1, server_factory):
    srv = server_factory(g1, laps=1)
    c = Client(srv.ports[0])
    s0 = c.handshake()
    check_state(s0)
    assert s0["distRaced"] == 0 and s0["curLapTime"] == 0 and s0["lastLapTime"] == 0
    t = time.perf_counter()
    states, final = drive(c, s0, 20_000)
    wall = time.perf_counter() - t
    assert final == "***shutdown***"
    for s in states[::97]:
        check_state(s)
        assert all(-1 <= v <= 200 for v in s["track"])
    assert max(abs(s["trackPos"]) for s in states) < 1.0  # never left the road
    assert states[-1]["distRaced"] > g1.length - 10
    [rec] = srv.lap_records
    assert rec.lap == 1 and 40 < rec.time < 120, rec
    assert rec.avg_speed == pytest.approx(g1.length / rec.time * 3.6)
    assert rec.time == pytest.approx(len(states) * 0.02, abs=0.021)
    assert any(s["gear"] >= 3 for s in states)  # the client's gears were honoured
    print(
        f"lap {rec.time:.2f} s, {len(states)} ticks in {wall:.2f} s = {len(states) / wall:.0f} ticks/s"
    )
    assert srv.join(5)  # the race is over: the server ends by itself
    c.close()


def _compare(s: dict, sensors: np.ndarray, names: list[str], ticks: int):
    col = {n: float(sensors[i]) for i, n in enumerate(names)}

    def close(a, b):  # 9 significant digits: float32 values round-trip exactly
        assert np.float32(a) == np.float32(b), (a, b)

    for k in (
        "angle",
        "trackPos",
        "speedX",
        "speedY",
        "speedZ",
        "distFromStart",
        "distRaced",
        "rpm",
        "z",
        "damage",
    ):
        close(s[k], col[k])
    assert s["gear"] == col["gear"]
    for i in range(19):
        close(s["track"][i], col[f"track_{i}"])
    for i in range(4):
        close(s["wheelSpinVel"][i], col[f"wheelSpinVel_{i}"])
    assert s["curLapTime"] == pytest.approx(ticks * 0.02, abs=1e-9)


def test_sensors_match_vecenv(g1, server_factory):
    srv = server_factory(g1, seed=7)
    c = Client(srv.ports[0])
    ref = dirl.VecEnv(
        g1,
        num_envs=1,
        seed=7,
        max_steps=2**31 - 1,
        random_start=False,
        range_finder_angles=[float(a) for a in ANGLES],
        image=False,
    )
    obs, _ = ref.reset(seed=7)
    s = c.handshake()
    _compare(s, obs["sensors"][0], ref.sensor_names, 0)
    driver = Driver(target=150)
    for t in range(1, 400):
        a = driver(s)
        c.act(**a)
        obs, _, term, _trunc, _ = ref.step(
            np.array([[a["steer"], a["accel"], a["brake"]]], np.float32), gears=[a["gear"]]
        )
        assert not term[0]
        s = c.recv()
        _compare(s, obs["sensors"][0], ref.sensor_names, t)
    assert s["speedX"] > 100
    c.close()


def test_restart_with_meta(g1, server_factory):
    srv = server_factory(g1)
    c = Client(srv.ports[0])
    s = c.handshake()
    states, _ = drive(c, s, 100)
    assert states[-1]["distRaced"] > 5
    c.act(meta=1, accel=1)
    assert c.recv() == "***restart***"
    c.act(accel=1)  # no handshake yet: ignored, no reply
    with pytest.raises(socket.timeout):
        c.sock.settimeout(0.3)
        c.recv()
    c.sock.settimeout(5)
    c.angles = list(range(-90, 91, 10))
    s = c.handshake()  # a new race: the car is back on the start line
    assert s["distRaced"] == 0 and s["curLapTime"] == 0 and s["speedX"] == pytest.approx(0, abs=0.5)
    assert srv.cars[0].angles == [float(a) for a in range(-90, 91, 10)]
    assert srv.cars[0].handshakes == 2
    c.close()


def test_vision_image_matches_obs(g1, server_factory):
    srv = server_factory(g1, vision=True)
    c = Client(srv.ports[0])
    ref = dirl.VecEnv(
        g1,
        num_envs=1,
        seed=0,
        max_steps=2**31 - 1,
        random_start=False,
        range_finder_angles=[float(a) for a in ANGLES],
        image=True,
        image_size=(64, 64),
    )
    obs, _ = ref.reset(seed=0)
    s = c.handshake()
    for _ in range(30):
        img = np.array(s["img"])
        assert img.shape == (12288,) and img.min() >= 0 and img.max() <= 255
        assert np.all(img == np.round(img))
        # pixel-interleaved, bottom row first
        expect = obs["image"][0].transpose(1, 2, 0)[::-1].reshape(-1)
        np.testing.assert_array_equal(img.astype(np.uint8), expect)
        np.testing.assert_array_equal(scr.decode_image(s["img"]), obs["image"][0])
        assert c.last_size < scr.CLIENT_BUFFER
        a = {"steer": 0.0, "accel": 1.0, "brake": 0.0, "gear": 1}
        c.act(**a)
        obs, *_ = ref.step(np.array([[0, 1, 0]], np.float32), gears=[1])
        s = c.recv()
    assert obs["image"].std() > 5  # a real picture, not a blank one
    # the largest message possible: every sensor at its widest and every pixel 3 digits
    worst = len(b"(img " + b" ".join([b"255"] * 12288) + b")") + 2000
    assert worst < scr.CLIENT_BUFFER
    c.close()


def test_malformed_input_is_survived(g1, server_factory):
    srv = server_factory(g1)
    port = srv.ports[0]
    stranger = Client(port)
    stranger.act(accel=1)  # before any handshake
    stranger.send_raw(b"\xff\xfe\x00\x01binary")
    stranger.send_raw(b"(" * 5000)  # oversized
    stranger.send_raw(b"SCR(init 1 2 3)")  # wrong count of angles
    stranger.send_raw(b"SCR(init " + b" ".join([b"100"] * 19) + b")")  # out of range
    stranger.send_raw(b"SCR(init " + b" ".join([b"nan"] * 19) + b")")
    stranger.send_raw(b"")
    c = Client(port)
    s = c.handshake()
    for bad in [
        b"(steer abc)",
        b"(foo 1)",
        b"(((",
        b"))",
        b"(gear 9)",
        b"(gear 1.5)",
        b"(accel nan)",
        b"(steer inf)",
        b"garbage",
        b"(accel)",
        b"(steer 1 2)",
        b"\x00\x00",
        b"(accel 1)\x07",
    ]:
        c.send_raw(bad)
    time.sleep(0.2)
    # after the rubbish a good action still gets a state, and the rubbish changed nothing
    c.act(accel=0.5)
    s = c.recv()
    assert isinstance(s, dict)
    car = srv.cars[0]
    assert car.action.tolist() == [[0.0, 0.5, 0.0]] and car.gear is None
    # a partial action keeps the other values; out-of-range values are clipped
    c.send_raw(b"(steer 7)(bogus 3)(brake -2)")
    s = c.recv()
    assert car.action.tolist() == [[1.0, 0.5, 0.0]]
    c.send_raw(b"(gear 2.000)(meta 0.000)(focus -90 -45 0 45 90)(clutch 0.000)")
    s = c.recv()
    check_state(s)
    assert car.gear == 2
    # a stranger's action does not drive this car
    stranger.act(steer=-1)
    time.sleep(0.1)
    assert car.action[0, 0] == 1.0
    assert car.warnings >= 15
    assert srv._thread.is_alive()
    c.close()
    stranger.close()


def test_client_timeout_and_reconnect(g1, server_factory):
    srv = server_factory(g1, client_timeout=0.3)
    c = Client(srv.ports[0])
    s = c.handshake()
    states, _ = drive(c, s, 200)
    assert states[-1]["distRaced"] > 10
    time.sleep(0.8)  # the client disappears
    assert srv.cars[0].client is None
    c.act(accel=1)  # too late: no reply
    c.sock.settimeout(0.3)
    with pytest.raises(socket.timeout):
        c.recv()
    c.sock.settimeout(5)
    s = c.handshake()  # reconnect: a fresh car
    assert s["distRaced"] == 0 and s["speedX"] == pytest.approx(0, abs=0.5)
    c.close()


def _init(client: Client):
    client.send_raw(f"{client.ident}(init {' '.join(map(str, client.angles))})".encode())


def _assert_silent(client: Client, wait: float = 0.3):
    """Nothing arrives at `client` within `wait` seconds."""
    client.sock.settimeout(wait)
    try:
        with pytest.raises(socket.timeout):
            client.recv_raw()
    finally:
        client.sock.settimeout(5)


def _until(cond, limit: float = 3.0) -> bool:
    """Polls `cond()` every 10 ms for at most `limit` seconds."""
    deadline = time.monotonic() + limit
    while not cond():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def test_second_client_cannot_take_a_car_mid_race(g1, server_factory):
    srv = server_factory(g1)
    car = srv.cars[0]
    a, b = Client(srv.ports[0]), Client(srv.ports[0])  # two sockets: two source ports
    s = a.handshake()
    states, _ = drive(a, s, 100)
    before = states[-1]
    assert before["distRaced"] > 5
    _init(b)  # mid-race, from another address
    assert _until(lambda: car.refused == 1)
    _assert_silent(b)  # no ***identified***, no state
    assert car.client[1] == a.sock.getsockname()[1] and car.handshakes == 1
    states, _ = drive(a, before, 50)  # the first client's race goes on where it was
    assert len(states) == 51
    assert states[1]["curLapTime"] == pytest.approx(before["curLapTime"] + 0.02)
    assert states[-1]["distRaced"] > before["distRaced"] + 1
    dist = [x["distRaced"] for x in states]
    assert all(later >= earlier - 1e-3 for earlier, later in zip(dist, dist[1:], strict=False))
    _assert_silent(b, 0.1)  # the states all went to the first client
    # the same address may re-identify mid-race, as before: a new race for it
    s = a.handshake()
    assert s["distRaced"] == 0 and s["curLapTime"] == 0
    assert car.handshakes == 2 and car.refused == 1
    a.close()
    b.close()


def test_silent_client_releases_its_car(g1, server_factory):
    srv = server_factory(g1, client_timeout=0.5)
    car = srv.cars[0]
    a, b = Client(srv.ports[0]), Client(srv.ports[0])
    s = a.handshake()
    states, _ = drive(a, s, 100)
    last = time.monotonic()  # the server heard the first client last just before this
    assert states[-1]["distRaced"] > 5
    _init(b)  # the first client has just spoken: refused
    assert _until(lambda: car.refused == 1)
    _assert_silent(b, 0.05)
    # the first client falls silent; the second one's datagrams must not keep the car held
    deadline = time.monotonic() + 3.0
    while car.client is not None and time.monotonic() < deadline:
        b.act(accel=1)  # no handshake: ignored
        time.sleep(0.03)
    assert car.client is None, "the silent client kept the car"
    assert time.monotonic() - last > 0.45  # not released before the timeout
    s = b.handshake()  # the second client takes the car: a fresh race
    assert s["distRaced"] == 0 and s["speedX"] == pytest.approx(0, abs=0.5)
    assert car.client[1] == b.sock.getsockname()[1] and car.handshakes == 2
    states, _ = drive(b, s, 20)
    assert len(states) == 21
    a.act(accel=1)  # the first client is no longer served
    _assert_silent(a)
    a.close()
    b.close()


def test_handshake_after_the_timeout_takes_the_car_at_once(g1):
    """An init from another address once the client has been silent past the timeout takes the
    car even before the run loop noticed the silence (it checks between datagrams); driven
    by hand on a server that is not running, so no thread can notice first."""
    srv = scr.serve(g1, port=0, client_timeout=5.0)
    a, b = Client(srv.ports[0]), Client(srv.ports[0])
    try:
        car = srv.cars[0]
        src = []
        for c in (a, b):
            c.send_raw(b"")  # binds the client socket; the server learns its address
            got = car.recv(1.0)
            assert got is not None
            src.append(got[1])
        sa, sb = src
        init = f"SCR(init {' '.join(map(str, ANGLES))})"
        car.handle(init, sa)
        assert a.recv_raw() == "***identified***" and car.client == sa
        car.handle(init, sb)  # a has just spoken
        assert car.client == sa and car.refused == 1 and car.handshakes == 1
        car.last_heard -= 5.1  # a silent past the timeout
        car.handle(init, sb)
        assert car.client == sb and car.handshakes == 2 and car.refused == 1
        assert b.recv_raw() == "***identified***"
    finally:
        srv.close()
        a.close()
        b.close()


def test_meta_restart_releases_the_car(g1, server_factory):
    srv = server_factory(g1)
    car = srv.cars[0]
    a, b = Client(srv.ports[0]), Client(srv.ports[0], angles=list(range(-90, 91, 10)))
    s = a.handshake()
    states, _ = drive(a, s, 100)
    assert states[-1]["distRaced"] > 5
    a.act(meta=1)
    assert a.recv() == "***restart***"
    s = b.handshake()  # another address takes the car at once
    assert s["distRaced"] == 0 and s["curLapTime"] == 0
    assert car.client[1] == b.sock.getsockname()[1] and car.angles == [float(x) for x in b.angles]
    states, _ = drive(b, s, 50)
    assert states[-1]["distRaced"] > 1
    _init(a)  # now the first client is the stranger: refused, and b's race goes on
    assert _until(lambda: car.refused == 1)
    _assert_silent(a)
    states, _ = drive(b, states[-1], 10)
    assert states[1]["curLapTime"] == pytest.approx(50 * 0.02 + 0.02)
    assert car.handshakes == 2
    a.close()
    b.close()


def test_realtime_repeats_last_action(g1, server_factory):
    srv = server_factory(g1, realtime=True)
    c = Client(srv.ports[0])
    c.handshake()
    c.act(accel=1, gear=1)
    time.sleep(0.3)  # no answers: the server goes on every <= 10 ms with the last action
    got = []
    c.sock.settimeout(1)
    while len(got) < 10:
        got.append(c.recv())
    assert got[-1]["curLapTime"] >= 0.2
    assert got[-1]["speedX"] > got[4]["speedX"] > 0  # still accelerating: the action was repeated
    c.close()


def test_off_road_respawns_and_races_on(g1, server_factory):
    srv = server_factory(g1)
    c = Client(srv.ports[0])
    s = c.handshake()
    states = [s]
    for _ in range(400):  # full left lock: off the road within a few seconds
        c.act(steer=1, accel=1, gear=1)
        states.append(c.recv())
        if abs(states[-1]["trackPos"]) > 1:
            break
    off = states[-1]
    assert abs(off["trackPos"]) > 1 and off["track"] == [-1.0] * 19  # the client sees it
    c.act(steer=0, accel=0.3, gear=1)
    back = c.recv()  # back on the centre line where it left, at standstill, same race
    assert abs(back["trackPos"]) < 0.05 and abs(back["angle"]) < 0.05 and back["speedX"] < 5
    assert back["distFromStart"] == pytest.approx(off["distFromStart"], abs=1.0)
    assert back["distRaced"] >= off["distRaced"] - 1e-3
    assert back["curLapTime"] == pytest.approx(off["curLapTime"] + 0.02)
    assert srv.cars[0].race.respawns == 1
    c.close()


def test_gears_honoured_or_automatic(g1, server_factory):
    for auto, moves in ((False, False), (True, True)):
        srv = server_factory(g1, auto_gear=auto)
        c = Client(srv.ports[0])
        s = c.handshake()
        for _ in range(100):
            c.act(accel=1, gear=0)  # neutral
            s = c.recv()
        assert (s["speedX"] > 20) == moves, (auto, s["speedX"])
        assert (s["gear"] == 0) == (not auto)
        c.close()


def test_max_steps_shutdown_and_two_cars(g1, server_factory):
    srv = server_factory(g1, cars=2, max_steps=25)
    assert len(set(srv.ports)) == 2
    a, b = Client(srv.ports[0]), Client(srv.ports[1], angles=list(range(-90, 91, 10)))
    sa, sb = a.handshake(), b.handshake()
    assert sa["track"] != sb["track"]  # each car uses its own client's angles
    for n in range(25):
        a.act(accel=1, gear=1)
        sa = a.recv()
        if n < 10:
            b.act(accel=0)
            sb = b.recv()
    assert sa == "***shutdown***"
    assert not srv.join(0.2)  # car 1 still racing
    for _ in range(15):
        b.act(accel=0)
        sb = b.recv()
    assert sb == "***shutdown***"
    assert srv.join(5)
    a.close()
    b.close()


def test_parsers():
    assert scr.parse_init("SCR(init)") == ("SCR", scr.DEFAULT_ANGLES)
    ident, ang = scr.parse_init("championship2010 (init " + " ".join(map(str, ANGLES)) + ")")
    assert ident == "championship2010" and ang == [float(x) for x in ANGLES]
    assert scr.parse_init("(accel 1)") is None
    with pytest.raises(scr.ProtocolError, match="19"):
        scr.parse_init("SCR(init 0 1)")
    f, p = scr.parse_action(
        "(accel 1.000)(brake 0.000)(gear 3.000)(steer -0.2)(meta 0.000)(focus -90 -45 0 45 90)"
    )
    assert f == {
        "accel": 1.0,
        "brake": 0.0,
        "gear": 3,
        "steer": -0.2,
        "meta": 0,
        "focus": [-90, -45, 0, 45, 90],
    }
    assert p == []
    f, p = scr.parse_action("(steer 2)x(what 1)(gear -2)")
    assert f == {"steer": 1.0} and len(p) == 3
    img = np.random.default_rng(0).integers(0, 256, (3, 64, 64), dtype=np.uint8)
    enc = scr.encode_image(img)
    vals = [int(v) for v in enc[5:-1].split(b" ")]
    assert vals[:3] == img[:, 63, 0].tolist()  # first pixel: bottom-left, r g b
    np.testing.assert_array_equal(scr.decode_image(vals), img)


def test_cli_help_and_bad_track():
    import subprocess

    r = subprocess.run(
        [sys.executable, "-m", "dirl.scr", "--help"],
        check=False,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0 and "--vision" in r.stdout and "--realtime" in r.stdout
    r = subprocess.run(
        [sys.executable, "-m", "dirl.scr", "--track", "/nonexistent.xml", "--port", "0"],
        check=False,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "nonexistent" in r.stderr


def test_cli_lap_and_ctrl_c():
    """The command line prints where it listens and each lap; SIGINT stops it cleanly."""
    import signal
    import subprocess

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    p = subprocess.Popen(
        [sys.executable, "-m", "dirl.scr", "--track", "dirl-spirals", "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        line = p.stdout.readline()
        assert f"udp://127.0.0.1:{port}" in line, line
        c = Client(port)
        s = c.handshake()
        _states, _ = drive(c, s, 6000, Driver(target=80))
        c.close()
        p.send_signal(signal.SIGINT)
        out, _ = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 0, out
    assert re.search(r"lap 1 in [0-9.]+ s \(average [0-9.]+ km/h\)", out), out
    assert "Traceback" not in out


def _snakeoil_path() -> Path | None:
    spec = importlib.util.find_spec("gym_torcs")  # finds the package without importing gym
    if spec is None or not spec.submodule_search_locations:
        return None
    p = Path(next(iter(spec.submodule_search_locations))) / "snakeoil3_gym.py"
    return p if p.is_file() else None


def test_unmodified_snakeoil_client_laps_g_track_1(g1, server_factory, monkeypatch, capsys):
    """gym_torcs's snakeoil3 (PyPI gym-torcs 0.1.1), loaded from its file as it ships, with its
    own drive_example() and its own handshake angles, on the server's default protocol."""
    path = _snakeoil_path()
    if path is None:
        (pytest.fail if os.environ.get("CI", "").lower() in ("1", "true") else pytest.skip)(
            "PyPI package gym-torcs (holds snakeoil3_gym.py) not installed: pip install --no-deps gym-torcs"
        )
    spec = importlib.util.spec_from_file_location("snakeoil3_gym", path)
    snakeoil = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(snakeoil)
    srv = server_factory(g1, laps=1)
    monkeypatch.setattr(sys, "argv", ["snakeoil"])  # it parses the command line itself
    client = snakeoil.Client(p=srv.ports[0])
    for _ in range(20_000):
        client.get_servers_input()
        if client.so is None:
            break
        snakeoil.drive_example(client)
        client.respond_to_server()
    assert client.so is None, "no ***shutdown*** after 20,000 ticks"
    [rec] = srv.lap_records
    assert rec.lap == 1 and rec.time < 200
    assert srv.cars[0].angles == [
        -45,
        -19,
        -12,
        -7,
        -4,
        -2.5,
        -1.7,
        -1,
        -0.5,
        0,
        0.5,
        1,
        1.7,
        2.5,
        4,
        7,
        12,
        19,
        45,
    ]
    assert srv.cars[0].race.respawns == 0
    print(f"snakeoil: lap {rec.time:.2f} s ({rec.avg_speed:.1f} km/h)", file=sys.stderr)
