"""dirl._core.ReplayRing: the Python API of the lock-free replay ring (issue 4)."""

import threading

import numpy as np
import pytest

from dirl._core import ReplayRing

IMG = (3, 8, 8)


def frame(i, shape=IMG, dtype=np.uint8):
    """A distinct observation for id ``i`` (every element depends on it)."""
    rng = np.random.default_rng(i)
    if dtype == np.uint8:
        return rng.integers(0, 256, shape, dtype=np.uint8)
    return rng.standard_normal(shape).astype(np.float32)


class Streams:
    """N envs with gymnasium NEXT_STEP auto-reset: the step that ends an episode returns the
    true final observation; the next observation the env shows is the reset one."""

    def __init__(self, n, seed, shape=IMG, dtype=np.uint8, p_end=0.2):
        self.n, self.shape, self.dtype, self.p_end = n, shape, dtype, p_end
        self.rng = np.random.default_rng(seed)
        self.next_id = 1
        self.cur = [self._new() for _ in range(n)]
        self.table = {}  # transition id -> (obs id, next id, terminated, truncated)

    def _new(self):
        self.next_id += 1
        return self.next_id - 1

    def step(self):
        obs_ids, next_ids, term, trunc, tids = [], [], [], [], []
        for e in range(self.n):
            o, x = self.cur[e], self._new()
            end = self.rng.random() < self.p_end
            te = bool(end and self.rng.random() < 0.5)
            tr = bool(end and not te)
            tid = self._new()
            self.table[tid] = (o, x, te, tr)
            obs_ids.append(o), next_ids.append(x), term.append(te), trunc.append(tr), tids.append(tid)
            self.cur[e] = self._new() if end else x  # reset observation after an end
        mk = lambda ids: np.stack([frame(i, self.shape, self.dtype) for i in ids])
        acts = np.array([[t, t + 0.25, t + 0.5] for t in tids], np.float32)
        return dict(
            obs=mk(obs_ids),
            actions=acts,
            rewards=np.array(tids, np.float32),
            terminated=np.array(term),
            truncated=np.array(trunc),
            next_obs=mk(next_ids),
        )

    def check(self, s):
        for k in range(len(s["rewards"])):
            tid = int(s["rewards"][k])
            o, x, te, tr = self.table[tid]
            assert s["actions"][k][0] == tid
            np.testing.assert_array_equal(s["obs"][k], frame(o, self.shape, self.dtype))
            np.testing.assert_array_equal(s["next_obs"][k], frame(x, self.shape, self.dtype))
            assert bool(s["terminated"][k]) == te and bool(s["truncated"][k]) == tr


def test_sample_returns_the_documented_arrays():
    ring = ReplayRing(100, IMG, np.uint8, seed=0)
    st = Streams(4, 0)
    ring.add_batch(**st.step())
    assert len(ring) == 4
    s = ring.sample(32)
    assert set(s) >= {"obs", "actions", "rewards", "next_obs", "terminated", "indices"}
    assert s["obs"].shape == (32, *IMG) and s["obs"].dtype == np.uint8
    assert s["next_obs"].shape == (32, *IMG) and s["next_obs"].dtype == np.uint8
    assert s["actions"].shape == (32, 3) and s["actions"].dtype == np.float32
    assert s["rewards"].shape == (32,) and s["rewards"].dtype == np.float32
    assert s["terminated"].dtype == np.bool_ and s["truncated"].dtype == np.bool_
    assert s["indices"].dtype == np.int64 and (0 <= s["indices"]).all() and (s["indices"] < 100).all()
    st.check(s)
    assert ring.capacity == 100 and ring.obs_shape == IMG and ring.obs_dtype == "uint8"
    assert "ReplayRing(capacity=100" in repr(ring)


def test_truncation_bootstraps_from_true_final_obs():
    """The bug of SB3's optimize_memory_usage and CleanRL: at a truncation the next slot holds
    the reset observation, not the true final one."""
    ring = ReplayRing(16, (2,), np.float32, seed=0)
    f = lambda v: np.full((1, 2), v, np.float32)
    add = lambda o, x, te, tr, r: ring.add_batch(f(o), np.zeros((1, 3)), [r], [te], [tr], f(x))
    add(0, 1, False, False, 0)
    add(1, 2, False, True, 1)  # truncated: final obs 2; env shows reset obs 10 next
    add(10, 11, False, False, 2)
    add(11, 12, True, False, 3)  # terminated: final obs 12, reset obs 20 next
    add(20, 21, False, False, 4)
    s = ring.sample(400)
    got = {int(r): (o[0], x[0], te, tr) for r, o, x, te, tr in
           zip(s["rewards"], s["obs"], s["next_obs"], s["terminated"], s["truncated"], strict=True)}
    assert got == {0: (0, 1, False, False), 1: (1, 2, False, True), 2: (10, 11, False, False),
                   3: (11, 12, True, False), 4: (20, 21, False, False)}
    # The target of a truncated transition bootstraps: terminated is False, next_obs is final.
    assert not got[1][2] and got[1][1] == 2


@pytest.mark.parametrize("capacity", [5, 17, 64])
@pytest.mark.parametrize("dtype,shape", [(np.uint8, IMG), (np.float32, (128,)), (np.uint8, (3, 5, 5))])
def test_every_sample_is_an_inserted_transition_across_wraparound(capacity, dtype, shape):
    ring = ReplayRing(capacity, shape, dtype, seed=capacity)
    st = Streams(2, capacity, shape, dtype, p_end=0.3)
    for _ in range(60):
        ring.add_batch(**st.step())
        assert len(ring) <= capacity
        st.check(ring.sample(16))


def test_each_observation_is_stored_once():
    ring = ReplayRing(1000, IMG, np.uint8, seed=0)
    st = Streams(4, 1, p_end=0.0)
    for _ in range(10):
        ring.add_batch(**st.step())
    assert len(ring) == 40
    assert ring.slots_written == 40 + 4  # one extra frame per episode start
    # 100,000 image transitions (3x64x64 uint8) fit in 1.3 GB.
    small = ReplayRing(1000, (3, 64, 64), np.uint8)
    assert small.nbytes / 1000 * 100_000 <= 1.3e9


def test_sampling_is_deterministic_given_the_seed():
    def run(seed):
        ring = ReplayRing(200, (4,), np.float32, seed=seed)
        st = Streams(3, 0, (4,), np.float32)
        for _ in range(20):
            ring.add_batch(**st.step())
        return ring.sample(64)["indices"]
    assert (run(1) == run(1)).all()
    assert not (run(1) == run(2)).all()


def test_sample_out_refills_in_place():
    ring = ReplayRing(100, IMG, np.uint8, seed=0)
    st = Streams(4, 0)
    ring.add_batch(**st.step())
    s = ring.sample(8)
    obs = s["obs"]
    s2 = ring.sample(8, out=s)
    assert s2 is s and s2["obs"] is obs
    st.check(s2)
    with pytest.raises(ValueError, match=r"obs has shape \(8, 3, 8, 8\), expected \(9, 3, 8, 8\)"):
        ring.sample(9, out=s)


def test_save_load_resumes(tmp_path):
    ring = ReplayRing(50, IMG, np.uint8, seed=3)
    st = Streams(2, 5)
    for _ in range(40):
        ring.add_batch(**st.step())
    ring.save(tmp_path / "ring.bin")
    back = ReplayRing.load(str(tmp_path / "ring.bin"))
    assert len(back) == len(ring) and back.capacity == 50 and back.seed == 3
    a, b = ring.sample(64), back.sample(64)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    st.check(b)
    for _ in range(30):
        back.add_batch(**st.step())
        st.check(back.sample(16))
    (tmp_path / "junk").write_bytes(b"junk")
    with pytest.raises(ValueError, match="not a saved replay ring"):
        ReplayRing.load(tmp_path / "junk")
    with pytest.raises(OSError):
        ReplayRing.load(tmp_path / "missing")


def test_bad_input_raises_clear_errors():
    ring = ReplayRing(8, (3, 64, 64), np.uint8)
    n = 4
    ok = dict(obs=np.zeros((n, 3, 64, 64), np.uint8), actions=np.zeros((n, 3), np.float32),
              rewards=np.zeros(n, np.float32), terminated=np.zeros(n, bool),
              truncated=np.zeros(n, bool), next_obs=np.zeros((n, 3, 64, 64), np.uint8))
    bad = lambda **kw: {**ok, **kw}
    with pytest.raises(ValueError, match=r"obs has shape \(4, 3, 64, 32\), expected \(N, 3, 64, 64\)"):
        ring.add_batch(**bad(obs=np.zeros((4, 3, 64, 32), np.uint8)))
    with pytest.raises(ValueError, match=r"next_obs has shape \(3, 3, 64, 64\), expected \(4, 3, 64, 64\)"):
        ring.add_batch(**bad(next_obs=np.zeros((3, 3, 64, 64), np.uint8)))
    with pytest.raises(TypeError, match="obs has dtype float32, expected uint8"):
        ring.add_batch(**bad(obs=np.zeros((n, 3, 64, 64), np.float32)))
    with pytest.raises(ValueError, match=r"actions has shape \(4, 2\), expected \(4, 3\)"):
        ring.add_batch(**bad(actions=np.zeros((n, 2))))
    with pytest.raises(ValueError, match="rewards has shape"):
        ring.add_batch(**bad(rewards=np.zeros(5)))
    with pytest.raises(TypeError, match="terminated has dtype float64, expected bool"):
        ring.add_batch(**bad(terminated=np.zeros(n)))
    big = {k: np.concatenate([v, v, v]) for k, v in ok.items()}
    with pytest.raises(ValueError, match="larger than the ring's capacity 8"):
        ring.add_batch(**big)
    with pytest.raises(ValueError, match="needs 10 slots"):  # 5 transitions + 5 episode starts
        ring.add_batch(**{k: np.concatenate([v, v[:1]]) for k, v in ok.items()})
    with pytest.raises(ValueError, match="empty"):
        ring.sample(4)
    ring.add_batch(**ok)  # 4 + 4 slots exactly fits
    with pytest.raises(ValueError, match="batch_size"):
        ring.sample(0)
    with pytest.raises(ValueError, match="stream"):
        ring.add_batch(**ok, stream=99)
    with pytest.raises(TypeError, match="obs_dtype"):
        ReplayRing(8, (4,), np.float64)
    with pytest.raises(ValueError, match="capacity"):
        ReplayRing(1, (4,), np.uint8)
    with pytest.raises(ValueError, match="obs_shape"):
        ReplayRing(8, (4, 0), np.uint8)
    # Non-contiguous input is fine (copied), lists are fine for the small arrays.
    ring2 = ReplayRing(8, (2,), np.float32)
    ring2.add_batch(np.zeros((2, 4), np.float32)[:, ::2], [[0, 0, 0]] * 2, [1, 2], [0, 1], [False, False],
                    np.ones((2, 2), np.float32))
    assert len(ring2) == 2


def test_concurrent_inserts_and_samples_are_exact():
    ring = ReplayRing(97, (3, 16, 16), np.uint8, seed=0)
    streams = [Streams(3, s, (3, 16, 16), p_end=0.2) for s in range(2)]
    # Distinct transition ids per writer.
    streams[1].next_id = 10**6
    batches = [[st.step() for _ in range(150)] for st in streams]
    errors, stop = [], threading.Event()

    def writer(w):
        for b in batches[w]:
            ring.add_batch(**b, stream=w)

    def sampler():
        try:
            while not stop.is_set():
                if len(ring):
                    s = ring.sample(32)
                    for st in streams:
                        ids = s["rewards"]
                        mine = (ids >= 10**6) == (st is streams[1])
                        st.check({k: v[mine] for k, v in s.items()})
        except Exception as e:  # noqa: BLE001
            errors.append(e)

    ts = [threading.Thread(target=writer, args=(w,)) for w in range(2)] + [threading.Thread(target=sampler)]
    for t in ts:
        t.start()
    for t in ts[:2]:
        t.join()
    stop.set()
    ts[2].join()
    assert not errors, errors[0]


def test_sample_never_changes_arrays_still_referenced():
    """sample() without out= may reuse the arrays of an earlier result, but only once nothing
    refers to them: kept results, views of them and weak references never see a change."""
    import weakref

    ring = ReplayRing(200, IMG, np.uint8, seed=0)
    st = Streams(4, 0)
    for _ in range(30):
        ring.add_batch(**st.step())
    kept = ring.sample(16)
    kept_copy = {k: v.copy() for k, v in kept.items()}
    view = ring.sample(16)["obs"][3:]  # only a view of this result survives
    view_copy = view.copy()
    weak = weakref.ref(ring.sample(16)["next_obs"])  # only a weak reference survives
    weak_copy = weak().copy()
    for _ in range(20):
        s = ring.sample(16)
        st.check(s)
        del s
    for k, v in kept.items():
        np.testing.assert_array_equal(v, kept_copy[k])
    np.testing.assert_array_equal(view, view_copy)
    assert weak() is None or np.array_equal(weak(), weak_copy)  # freed, or unchanged
    # An array made read-only and dropped is not handed out again to be written.
    s = ring.sample(16)
    s["rewards"].flags.writeable = False
    del s
    s = ring.sample(16)
    assert all(v.flags.writeable for v in s.values())
    st.check(s)
    # A result of another batch size is fresh and complete.
    s = ring.sample(5)
    assert s["obs"].shape == (5, *IMG)
    st.check(s)
