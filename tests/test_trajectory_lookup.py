"""trajectory_eval's segment lookup (time buckets + bisection, firmware/core/src/trajectory.c)
against the definition it replaced: the linear scan over seg_start_t_s and the out-of-line
advance()/fw_sinf() of before, both kept here verbatim as C and compiled with the core's flags
next to the current trajectory.c. The chosen segment and every output bit must be the same for
any t (segment starts exactly, their float neighbours, zero-duration segments, t < 0, -0, NaN,
+-inf, t >= total, random bit patterns), on the built-in trajectories and on made-up ones
(clustered starts, overflowing and denormal durations); the host core's own trajectory_eval is
compared with the old definition too."""
from __future__ import annotations

import importlib
import re
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CORE_SRC = ROOT / "firmware" / "core" / "src"
CORE_INC = ROOT / "firmware" / "core" / "include"
GEN_INC = ROOT / "firmware" / "generated"

# The lookup and advance() as they were before the bucket lookup (commit 66a1720), renamed.
OLD_C = r"""
static void old_advance(const float p0[3], float v, float w, float tau, float p[3])
{
    const float half = 0.5f * w * tau;
    float sinc, s, c;
    if (fw_fabsf_inline(half) < 1.0e-3f) {
        const float h2 = half * half;
        sinc = 1.0f - h2 * (1.0f / 6.0f) * (1.0f - h2 * (1.0f / 20.0f));
    } else {
        sinc = fw_sinf(half) / half;
    }
    fw_sincosf_inline(p0[2] + half, &s, &c);
    p[0] = p0[0] + v * tau * sinc * c;
    p[1] = p0[1] + v * tau * sinc * s;
    p[2] = p0[2] + w * tau;
}

static uint32_t old_scan(const trajectory_t *tr, float t_s)
{
    uint16_t i = 0u;
    while ((uint16_t)(i + 1u) < tr->n_segments && !(t_s < tr->seg_start_t_s[i + 1u])) {
        i++;
    }
    return i;
}

void old_trajectory_eval(const trajectory_t *tr, float t_s, traj_point_t *pt)
{
    uint16_t i;
    if (tr->n_segments == 0u || !(t_s < tr->total_s)) {
        memcpy(pt->pose, (tr->n_segments == 0u) ? tr->start_pose : tr->end_pose, sizeof(pt->pose));
        pt->v_m_s = 0.0f;
        pt->w_rad_s = 0.0f;
        pt->done = 1u;
        return;
    }
    if (t_s < 0.0f) {
        t_s = 0.0f;
    }
    i = (uint16_t)old_scan(tr, t_s);
    old_advance(tr->seg_start_pose[i], tr->seg[i].v_m_s, tr->seg[i].w_rad_s,
                t_s - tr->seg_start_t_s[i], pt->pose);
    pt->v_m_s = tr->seg[i].v_m_s;
    pt->w_rad_s = tr->seg[i].w_rad_s;
    pt->done = 0u;
}

/* The chosen segment for 0 <= t < total (t already clamped as trajectory_eval does). */
uint32_t old_index(const trajectory_t *tr, float t_s) { return old_scan(tr, t_s); }
uint32_t new_index(const trajectory_t *tr, float t_s) { return segment_at(tr, t_s); }

/* out: n x 6 floats (pose[3], v, w, done) */
void eval_many(const trajectory_t *tr, const float *t, size_t n, float *out, int old)
{
    size_t k;
    for (k = 0; k < n; k++) {
        traj_point_t pt;
        memset(&pt, 0, sizeof(pt));
        if (old) {
            old_trajectory_eval(tr, t[k], &pt);
        } else {
            trajectory_eval(tr, t[k], &pt);
        }
        memcpy(out + 6 * k, pt.pose, sizeof(pt.pose));
        out[6 * k + 3] = pt.v_m_s;
        out[6 * k + 4] = pt.w_rad_s;
        out[6 * k + 5] = (float)pt.done;
    }
}
"""

CDEF = r"""
typedef struct { float turn_rad; float duration_s; float v_m_s; float w_rad_s; } traj_segment_t;
typedef struct {
    uint16_t n_segments; float seg_start_t_s[...]; float total_s; float bucket_per_s;
    uint8_t bucket_first[...]; ...;
} trajectory_t;
typedef struct { float pose[3]; float v_m_s; float w_rad_s; uint8_t done; } traj_point_t;
int trajectory_init(trajectory_t *tr, const float start_pose[3], const traj_segment_t *seg,
                    uint16_t n);
int trajectory_load_builtin(trajectory_t *tr, uint16_t id);
void trajectory_eval(const trajectory_t *tr, float t_s, traj_point_t *pt);
void old_trajectory_eval(const trajectory_t *tr, float t_s, traj_point_t *pt);
uint32_t old_index(const trajectory_t *tr, float t_s);
uint32_t new_index(const trajectory_t *tr, float t_s);
void eval_many(const trajectory_t *tr, const float *t, size_t n, float *out, int old);
"""


@pytest.fixture(scope="module")
def mod(tmp_path_factory):
    cffi = pytest.importorskip("cffi")
    from host.core.build import CORE_CFLAGS

    d = tmp_path_factory.mktemp("trajlookup")
    ffi = cffi.FFI()
    ffi.cdef(CDEF)
    ffi.set_source("_trajlookup", '#include "trajectory.c"\n' + OLD_C,
                   sources=[str(CORE_SRC / "fw_math.c")],
                   include_dirs=[str(CORE_SRC), str(CORE_INC), str(GEN_INC)],
                   extra_compile_args=CORE_CFLAGS + ["-Wall", "-Wextra"], libraries=["m"])
    ffi.compile(tmpdir=str(d))
    sys.path.insert(0, str(d))
    try:
        m = importlib.import_module("_trajlookup")
    finally:
        sys.path.remove(str(d))
    return m


def builtin_ids() -> dict[str, int]:
    text = (GEN_INC / "trajectories.h").read_text()
    return {m.group(1): int(m.group(2))
            for m in re.finditer(r"#define TRAJ_ID_([A-Z0-9_]+) (\d+)", text)}


def f32(x) -> np.ndarray:
    return np.asarray(x, np.float32)


def times(starts: np.ndarray, total: float, rng) -> np.ndarray:
    """Every start and its float neighbours, the ends, the specials, random times over the
    trajectory and around it, the app's tick grid, random bit patterns."""
    s = f32(list(starts) + [total])
    up, down = np.nextafter(s, f32(np.inf)), np.nextafter(s, f32(-np.inf))
    special = f32([0.0, -0.0, -1e-30, -1e-3, -1.0, -1e30, -np.inf, np.inf, np.nan, 1e38,
                   np.finfo(np.float32).tiny, 1e-45])
    span = total if np.isfinite(total) and total > 0 else 1e30
    uni = f32(rng.uniform(-0.05 * span, 1.05 * span, 6000))
    grid = f32(np.arange(0, min(span, 200.0) + 1.0, 0.02))   # the 50 Hz clock's times
    bits = rng.integers(0, 2**32, 2000, dtype=np.uint64).astype(np.uint32).view(np.float32)
    return np.concatenate([s, up, down, special, uni, grid, bits]).astype(np.float32)


def segments_of(spec) -> list[tuple[float, float, float, float]]:
    return [tuple(float(x) for x in s) for s in spec]


def made_up() -> dict[str, list]:
    rng = np.random.default_rng(7)
    out = {}

    def rand_seg(dur):
        return (rng.uniform(-1, 1) * (rng.random() < 0.5), dur, rng.uniform(0, 0.5),
                rng.uniform(-2, 2) * (rng.random() < 0.7))
    for k in range(6):
        durs = []
        for _ in range(32):
            r = rng.random()
            durs.append(0.0 if r < 0.2 else rng.uniform(1e-7, 1e-3) if r < 0.35
                        else rng.uniform(0.1, 6.0))
        out[f"random-32-{k}"] = [rand_seg(d) for d in durs]
    out["equal-32"] = [rand_seg(1.4047) for _ in range(32)]
    out["bucket-aligned"] = [rand_seg(0.5) for _ in range(32)]   # starts on bucket edges
    out["one"] = [rand_seg(3.0)]
    out["two"] = [rand_seg(1.0), rand_seg(2.0)]
    out["all-zero"] = [rand_seg(0.0) for _ in range(5)]
    out["zero-ends"] = ([rand_seg(0.0)] * 3 + [rand_seg(2.0), rand_seg(0.0), rand_seg(0.0),
                        rand_seg(1.5)] + [rand_seg(0.0)] * 4)
    out["clustered"] = [rand_seg(1e-6) for _ in range(31)] + [rand_seg(100.0)]
    out["clustered-late"] = [rand_seg(100.0)] + [rand_seg(1e-5) for _ in range(31)]
    out["overflow"] = [rand_seg(3e38) for _ in range(3)] + [rand_seg(1.0)]
    out["denormal"] = [rand_seg(1e-45) for _ in range(4)]
    out["huge-span"] = [rand_seg(1e-30), rand_seg(1e30), rand_seg(1e-30), rand_seg(5.0)]
    out["none"] = []
    return out


def init(lib_, ffi_, start, segs):
    tr = ffi_.new("trajectory_t *")
    cseg = ffi_.new("traj_segment_t[]", max(len(segs), 1))
    for i, s in enumerate(segs):
        cseg[i].turn_rad, cseg[i].duration_s, cseg[i].v_m_s, cseg[i].w_rad_s = s
    assert lib_.trajectory_init(tr, ffi_.new("float[3]", list(start)), cseg, len(segs)) == 0
    return tr


def check_same(m, tr, rng, label):
    lib, ffi = m.lib, m.ffi
    n = tr.n_segments
    starts = f32([tr.seg_start_t_s[i] for i in range(n)])
    total = float(tr.total_s)
    t = times(starts, total, rng)
    out = {}
    for old in (0, 1):
        buf = np.zeros((len(t), 6), np.float32)
        lib.eval_many(tr, ffi.from_buffer("float[]", t), len(t),
                      ffi.from_buffer("float[]", buf), old)
        out[old] = buf
    bad = np.nonzero(np.any(out[0].view(np.uint32) != out[1].view(np.uint32), axis=1))[0]
    assert bad.size == 0, f"{label}: {bad.size} times differ, first t={t[bad[0]]!r}"
    # the segment itself (lap 2 of the figure-eight repeats lap 1's v, w)
    if n:
        inside = t[(t < np.float32(total)) & ~np.isnan(t)]
        inside = np.where(inside < 0, np.float32(0), inside)
        idx_new = [lib.new_index(tr, float(x)) for x in inside]
        idx_old = [lib.old_index(tr, float(x)) for x in inside]
        assert idx_new == idx_old, label
        # not vacuous: every segment of positive length that starts before the end was chosen
        ends = np.append(starts[1:], f32(total))
        assert set(idx_old) >= {i for i in range(n) if starts[i] < ends[i]}, label
    return t, out[1]


def test_builtin_trajectories_choose_the_same_segment_bit_for_bit(mod):
    rng = np.random.default_rng(1)
    ids = builtin_ids()
    assert "FIGURE_EIGHT" in ids and len(ids) >= 5
    for name, tid in ids.items():
        tr = mod.ffi.new("trajectory_t *")
        assert mod.lib.trajectory_load_builtin(tr, tid) == 0
        check_same(mod, tr, rng, name)


def test_made_up_trajectories_choose_the_same_segment_bit_for_bit(mod):
    rng = np.random.default_rng(2)
    for label, spec in made_up().items():
        tr = init(mod.lib, mod.ffi, (0.3, -0.2, 2.9), segments_of(spec))
        check_same(mod, tr, rng, label)


def test_the_buckets_are_used_and_the_edge_cases_are_guarded(mod):
    lib, ffi = mod.lib, mod.ffi
    tr = ffi.new("trajectory_t *")
    assert lib.trajectory_load_builtin(tr, builtin_ids()["FIGURE_EIGHT"]) == 0
    assert tr.n_segments == 32
    nb = len(tr.bucket_first) - 1
    assert tr.bucket_per_s == pytest.approx(nb / tr.total_s, rel=1e-6)
    first = [tr.bucket_first[b] for b in range(nb + 1)]
    # 32 equal segments over 64 buckets: every bucket holds at most one start
    assert first[0] == 0 and first[-1] == 31 and max(np.diff(first)) <= 1
    assert all(a <= b for a, b in zip(first, first[1:]))
    for label, expect_scale in (("overflow", 0.0), ("denormal", 0.0), ("all-zero", 0.0)):
        t2 = init(lib, ffi, (0, 0, 0), segments_of(made_up()[label]))
        assert t2.bucket_per_s == expect_scale, label


def test_host_core_trajectory_eval_matches_the_old_definition(mod):
    from host.core import ffi as hffi, lib as hlib

    rng = np.random.default_rng(3)
    cases = []
    for name, tid in builtin_ids().items():
        h = hffi.new("trajectory_t *")
        o = mod.ffi.new("trajectory_t *")
        assert hlib.trajectory_load_builtin(h, tid) == 0
        assert mod.lib.trajectory_load_builtin(o, tid) == 0
        cases.append((name, h, o))
    for label in ("random-32-0", "zero-ends", "clustered", "overflow"):
        segs = segments_of(made_up()[label])
        cases.append((label, init(hlib, hffi, (0.3, -0.2, 2.9), segs),
                      init(mod.lib, mod.ffi, (0.3, -0.2, 2.9), segs)))
    hp, op = hffi.new("traj_point_t *"), mod.ffi.new("traj_point_t *")
    for label, h, o in cases:
        starts = f32([o.seg_start_t_s[i] for i in range(o.n_segments)])
        t = times(starts, float(o.total_s), rng)[::4]
        for x in t:
            hlib.trajectory_eval(h, float(x), hp)
            mod.lib.old_trajectory_eval(o, float(x), op)
            got = f32(list(hp.pose) + [hp.v_m_s, hp.w_rad_s]).view(np.uint32)
            want = f32(list(op.pose) + [op.v_m_s, op.w_rad_s]).view(np.uint32)
            assert np.array_equal(got, want) and hp.done == op.done, (label, x)
