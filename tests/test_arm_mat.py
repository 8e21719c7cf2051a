"""The CMSIS-DSP matrix subset (firmware/core/src/arm_mat_*.c) against numpy and against the
real CMSIS-DSP (PyPI cmsisdsp), including the failure paths.

Tolerances: a product/sum of length n may differ from the exact float64 result by
gamma_n (|A||B|)_ij with gamma_n = n u / (1 - n u), u = 2^-24 (the standard dot-product
bound); add/sub/scale are single IEEE operations, so they must be bit-identical to numpy
float32 and to cmsisdsp; trans is exact. Inverse: ||A X - I||_max <= 10 n cond(A) eps.

Note on cmsisdsp (1.10.x): its Python wrappers do not check sizes (a 2x2 + 2x3 "succeeds"),
so size-mismatch behaviour is checked on ours only, and its inverse returns SUCCESS for most
float32 rank-deficient matrices (pivot left at round-off); ours must report SINGULAR.
"""
from __future__ import annotations

import cmsisdsp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from host.core import ffi, lib

EPS = float(np.finfo(np.float32).eps)
U = EPS / 2
SUCCESS = lib.ARM_MATH_SUCCESS
SIZE = lib.ARM_MATH_SIZE_MISMATCH
ARG = lib.ARM_MATH_ARGUMENT_ERROR
SINGULAR = lib.ARM_MATH_SINGULAR
NANINF = lib.ARM_MATH_NANINF
SENTINEL = np.float32(-12345.5)


class Mat:
    """A float32 numpy array and an arm_matrix_instance_f32 viewing it (kept alive together)."""

    def __init__(self, a, rows: int | None = None, cols: int | None = None):
        self.a = np.ascontiguousarray(np.array(a, dtype=np.float32))
        if self.a.ndim == 1:
            self.a = self.a.reshape(1, -1)
        r, c = self.a.shape
        self.ptr = ffi.cast("float32_t *", ffi.from_buffer(self.a))
        self.inst = ffi.new("arm_matrix_instance_f32 *",
                            [r if rows is None else rows, c if cols is None else cols, self.ptr])

    @classmethod
    def empty(cls, r: int, c: int) -> "Mat":
        return cls(np.full((r, c), SENTINEL, dtype=np.float32))

    def view(self, offset: int, rows: int, cols: int):
        """An instance on this storage starting `offset` floats in (for overlap tests)."""
        return ffi.new("arm_matrix_instance_f32 *", [rows, cols, self.ptr + offset])


def bits(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float32).view(np.uint32)


def gamma(n: int) -> float:
    return n * U / (1 - n * U)


def assert_dot_bound(got, a, b):
    a64 = np.asarray(a, np.float64)
    b64 = np.asarray(b, np.float64)
    exact = a64 @ b64
    bound = gamma(a64.shape[-1]) * (np.abs(a64) @ np.abs(b64)) + 1e-37
    assert np.all(np.abs(np.asarray(got, np.float64) - exact) <= bound)


elem = st.floats(-1e3, 1e3, width=32)
dim = st.integers(1, 6)


@st.composite
def mat_pair_for_mult(draw):
    m, n, p = draw(dim), draw(dim), draw(dim)
    a = draw(hnp.arrays(np.float32, (m, n), elements=elem))
    b = draw(hnp.arrays(np.float32, (n, p), elements=elem))
    return a, b


@st.composite
def same_shape_pair(draw):
    m, n = draw(dim), draw(dim)
    return (draw(hnp.arrays(np.float32, (m, n), elements=elem)),
            draw(hnp.arrays(np.float32, (m, n), elements=elem)))


# ---------------------------------------------------------------- init

def test_init_sets_fields_and_tolerates_null():
    buf = ffi.new("float32_t[6]")
    s = ffi.new("arm_matrix_instance_f32 *")
    lib.arm_mat_init_f32(s, 2, 3, buf)
    assert (s.numRows, s.numCols, s.pData) == (2, 3, buf)
    lib.arm_mat_init_f32(ffi.NULL, 2, 3, buf)   # no crash


# ---------------------------------------------------------------- mult

@settings(max_examples=400, deadline=None)
@given(mat_pair_for_mult())
def test_mult_against_numpy_and_cmsisdsp(ab):
    a, b = ab
    A, B, D = Mat(a), Mat(b), Mat.empty(a.shape[0], b.shape[1])
    assert lib.arm_mat_mult_f32(A.inst, B.inst, D.inst) == SUCCESS
    assert_dot_bound(D.a, a, b)
    status, ref = cmsisdsp.arm_mat_mult_f32(a, b)
    assert status == 0
    assert_dot_bound(ref, a, b)
    # both accumulate one sum in k order; allow the dot bound between them as well
    assert np.all(np.abs(D.a.astype(float) - ref) <= 2 * gamma(a.shape[1]) * (np.abs(a.astype(float)) @ np.abs(b.astype(float))) + 1e-37)


def test_mult_edge_inputs():
    rng = np.random.default_rng(1)
    for n in range(1, 7):
        a = rng.standard_normal((n, n)).astype(np.float32)
        eye = np.eye(n, dtype=np.float32)
        for left, right, want in ((a, eye, a), (eye, a, a), (a, np.zeros((n, n)), np.zeros((n, n)))):
            D = Mat.empty(n, n)
            assert lib.arm_mat_mult_f32(Mat(left).inst, Mat(right).inst, D.inst) == SUCCESS
            assert np.array_equal(D.a, np.float32(want))
    # row times column and column times row
    r = Mat([[1, 2, 3]])
    c = Mat([[4], [5], [6]])
    d = Mat.empty(1, 1)
    assert lib.arm_mat_mult_f32(r.inst, c.inst, d.inst) == SUCCESS and d.a[0, 0] == 32
    d = Mat.empty(3, 3)
    assert lib.arm_mat_mult_f32(c.inst, r.inst, d.inst) == SUCCESS
    assert np.array_equal(d.a, np.outer([4, 5, 6], [1, 2, 3]).astype(np.float32))


def test_mult_size_mismatch_leaves_dst_untouched():
    A, B = Mat(np.ones((2, 3))), Mat(np.ones((3, 4)))
    for dst_shape in ((2, 3), (3, 4), (4, 2), (2, 5), (1, 4)):
        D = Mat.empty(*dst_shape)
        assert lib.arm_mat_mult_f32(A.inst, B.inst, D.inst) == SIZE
        assert np.all(D.a == SENTINEL)
    D = Mat.empty(2, 4)
    assert lib.arm_mat_mult_f32(A.inst, Mat(np.ones((2, 4))).inst, D.inst) == SIZE
    assert lib.arm_mat_mult_f32(B.inst, A.inst, D.inst) == SIZE
    assert np.all(D.a == SENTINEL)


def test_mult_rejects_aliasing_and_null():
    P = Mat(np.eye(3) * 2)
    Q = Mat(np.eye(3))
    # the thesis's arm_mat_mult_f32(&A, &Pk, &Pk): refused, not silently wrong
    assert lib.arm_mat_mult_f32(Q.inst, P.inst, P.inst) == ARG
    assert lib.arm_mat_mult_f32(P.inst, Q.inst, P.inst) == ARG
    assert np.array_equal(P.a, np.eye(3, dtype=np.float32) * 2)
    big = Mat.empty(1, 20)
    A = Mat(np.ones((2, 2)))
    # destination overlapping the tail of a source stored in the same buffer
    src = big.view(0, 2, 2)
    dst = big.view(3, 2, 2)
    assert lib.arm_mat_mult_f32(src, A.inst, dst) == ARG
    dst_ok = big.view(4, 2, 2)  # adjacent, not overlapping
    big.a[0, :4] = 1
    assert lib.arm_mat_mult_f32(src, A.inst, dst_ok) == SUCCESS
    assert np.array_equal(big.a[0, 4:8], np.float32([2, 2, 2, 2]))
    assert lib.arm_mat_mult_f32(ffi.NULL, A.inst, A.inst) == ARG
    nul = ffi.new("arm_matrix_instance_f32 *", [2, 2, ffi.NULL])
    assert lib.arm_mat_mult_f32(A.inst, Mat(np.ones((2, 2))).inst, nul) == ARG


# ---------------------------------------------------------------- add / sub / scale

@settings(max_examples=300, deadline=None)
@given(same_shape_pair())
def test_add_sub_bit_identical_to_numpy_and_cmsisdsp(ab):
    a, b = ab
    for fn, npop, ref in ((lib.arm_mat_add_f32, np.add, cmsisdsp.arm_mat_add_f32),
                          (lib.arm_mat_sub_f32, np.subtract, cmsisdsp.arm_mat_sub_f32)):
        D = Mat.empty(*a.shape)
        assert fn(Mat(a).inst, Mat(b).inst, D.inst) == SUCCESS
        assert np.array_equal(bits(D.a), bits(npop(a, b)))
        status, theirs = ref(a, b)
        assert status == 0 and np.array_equal(bits(D.a), bits(theirs))


@settings(max_examples=300, deadline=None)
@given(same_shape_pair(), elem)
def test_scale_bit_identical_to_numpy_and_cmsisdsp(ab, k):
    a, _ = ab
    D = Mat.empty(*a.shape)
    assert lib.arm_mat_scale_f32(Mat(a).inst, k, D.inst) == SUCCESS
    assert np.array_equal(bits(D.a), bits(a * np.float32(k)))
    status, theirs = cmsisdsp.arm_mat_scale_f32(a, k)
    assert status == 0 and np.array_equal(bits(D.a), bits(theirs))


def test_add_sub_scale_in_place():
    rng = np.random.default_rng(4)
    a = rng.standard_normal((4, 3)).astype(np.float32)
    b = rng.standard_normal((4, 3)).astype(np.float32)
    A, B = Mat(a), Mat(b)
    assert lib.arm_mat_add_f32(A.inst, B.inst, A.inst) == SUCCESS      # A += B
    assert np.array_equal(A.a, a + b)
    assert lib.arm_mat_sub_f32(A.inst, B.inst, B.inst) == SUCCESS      # B = A - B
    assert np.array_equal(B.a, (a + b) - b)
    assert lib.arm_mat_add_f32(A.inst, A.inst, A.inst) == SUCCESS      # A = A + A
    assert np.array_equal(A.a, (a + b) * 2)
    assert lib.arm_mat_sub_f32(A.inst, A.inst, A.inst) == SUCCESS      # A = A - A
    assert np.array_equal(A.a, np.zeros_like(a))
    C = Mat(a)
    assert lib.arm_mat_scale_f32(C.inst, -0.5, C.inst) == SUCCESS
    assert np.array_equal(C.a, a * np.float32(-0.5))
    # same pData through a second instance works too
    alias = ffi.new("arm_matrix_instance_f32 *", [4, 3, C.ptr])
    assert lib.arm_mat_scale_f32(C.inst, 2.0, alias) == SUCCESS
    assert np.array_equal(C.a, a * np.float32(-1.0))


def test_add_sub_scale_size_mismatch_and_null():
    A = Mat(np.ones((2, 3)))
    for fn in (lib.arm_mat_add_f32, lib.arm_mat_sub_f32):
        for b_shape, d_shape in (((3, 2), (2, 3)), ((2, 2), (2, 3)), ((2, 3), (3, 2)),
                                 ((2, 3), (2, 2)), ((1, 3), (1, 3))):
            D = Mat.empty(*d_shape)
            assert fn(A.inst, Mat(np.ones(b_shape)).inst, D.inst) == SIZE
            assert np.all(D.a == SENTINEL)
        assert fn(ffi.NULL, A.inst, A.inst) == ARG
        assert fn(A.inst, ffi.NULL, A.inst) == ARG
        assert fn(A.inst, A.inst, ffi.NULL) == ARG
    for d_shape in ((3, 2), (2, 2), (1, 6)):
        D = Mat.empty(*d_shape)
        assert lib.arm_mat_scale_f32(A.inst, 2.0, D.inst) == SIZE
        assert np.all(D.a == SENTINEL)
    assert lib.arm_mat_scale_f32(ffi.NULL, 2.0, A.inst) == ARG


# ---------------------------------------------------------------- trans

@settings(max_examples=300, deadline=None)
@given(same_shape_pair())
def test_trans_exact_against_numpy_and_cmsisdsp(ab):
    a, _ = ab
    D = Mat.empty(a.shape[1], a.shape[0])
    assert lib.arm_mat_trans_f32(Mat(a).inst, D.inst) == SUCCESS
    assert np.array_equal(bits(D.a), bits(a.T))
    status, theirs = cmsisdsp.arm_mat_trans_f32(a)
    assert status == 0 and np.array_equal(bits(D.a), bits(theirs))


def test_trans_size_mismatch_aliasing_null():
    A = Mat(np.arange(6).reshape(2, 3))
    for d_shape in ((2, 3), (3, 3), (2, 2), (6, 1)):
        D = Mat.empty(*d_shape)
        assert lib.arm_mat_trans_f32(A.inst, D.inst) == SIZE
        assert np.all(D.a == SENTINEL)
    S = Mat(np.arange(9).reshape(3, 3))
    assert lib.arm_mat_trans_f32(S.inst, S.inst) == ARG                # in place refused
    assert np.array_equal(S.a, np.arange(9).reshape(3, 3).astype(np.float32))
    big = Mat.empty(1, 12)
    assert lib.arm_mat_trans_f32(big.view(0, 2, 3), big.view(5, 3, 2)) == ARG
    assert lib.arm_mat_trans_f32(big.view(0, 2, 3), big.view(6, 3, 2)) == SUCCESS
    assert lib.arm_mat_trans_f32(ffi.NULL, S.inst) == ARG
    assert lib.arm_mat_trans_f32(S.inst, ffi.NULL) == ARG


# ---------------------------------------------------------------- vec_mult

@settings(max_examples=300, deadline=None)
@given(same_shape_pair())
def test_vec_mult_against_numpy_and_cmsisdsp(ab):
    a, b = ab
    v = np.ascontiguousarray(b[0])                        # numCols long
    out = np.full(a.shape[0], SENTINEL, dtype=np.float32)
    lib.arm_mat_vec_mult_f32(Mat(a).inst, ffi.cast("float32_t *", ffi.from_buffer(v)),
                             ffi.cast("float32_t *", ffi.from_buffer(out)))
    assert_dot_bound(out, a, v)
    theirs = np.asarray(cmsisdsp.arm_mat_vec_mult_f32(a, v), dtype=np.float32)
    assert_dot_bound(theirs, a, v)


def test_vec_mult_null_is_ignored():
    out = np.full(2, SENTINEL, dtype=np.float32)
    po = ffi.cast("float32_t *", ffi.from_buffer(out))
    lib.arm_mat_vec_mult_f32(ffi.NULL, po, po)
    lib.arm_mat_vec_mult_f32(Mat(np.eye(2)).inst, ffi.NULL, po)
    assert np.all(out == SENTINEL)


# ---------------------------------------------------------------- inverse

def inverse(a) -> tuple[int, np.ndarray, np.ndarray]:
    """(status, inverse, source after the call)."""
    A = Mat(a)
    n = A.a.shape[0]
    D = Mat.empty(n, n)
    status = lib.arm_mat_inverse_f32(A.inst, D.inst)
    return status, D.a, A.a


def residual(a, x) -> float:
    a = np.asarray(a, np.float64)
    return float(np.abs(a @ np.asarray(x, np.float64) - np.eye(len(a))).max())


def random_with_cond(rng, n: int, cond: float) -> np.ndarray:
    u, _ = np.linalg.qr(rng.standard_normal((n, n)))
    v, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return ((u * np.logspace(0, -np.log10(cond), n)) @ v.T).astype(np.float32)


def test_inverse_regressions_from_old_cmsis_bugs():
    status, x, _ = inverse([[0, 3], [4, 5]])          # zero first pivot: swap, succeed
    assert status == SUCCESS
    assert np.allclose(x, np.linalg.inv([[0, 3], [4, 5]]), rtol=1e-6, atol=1e-7)
    status, _, _ = inverse([[1, 2], [2, 4]])          # singular only after the swap
    assert status == SINGULAR
    # and the real CMSIS-DSP agrees on both
    assert cmsisdsp.arm_mat_inverse_f32(np.float32([[0, 3], [4, 5]]))[0] == 0
    assert cmsisdsp.arm_mat_inverse_f32(np.float32([[1, 2], [2, 4]]))[0] == SINGULAR


@pytest.mark.parametrize("m, cmsis_too", [
    ([[0.0]], True), ([[0, 0], [0, 0]], True), ([[0, 0], [0, 1]], True), ([[1, 0], [0, 0]], True),
    ([[1, 2, 3], [2, 4, 6], [1, 1, 1]], True), ([[1, 2, 3], [4, 5, 6], [7, 8, 9]], True),
    ([[1, 2, 3, 4], [2, 4, 6, 8], [0, 1, 0, 1], [1, 0, 1, 0]], True),
    ([[0, 1, 2], [0, 3, 4], [0, 5, 6]], True),             # zero column
    ([[1, 1], [1, 1 + 2 ** -23]], False),                  # cond ~ 1.7e7: float32-singular
    ([[1e-39]], False), ([[1e-39, 0], [0, 1]], False),     # subnormal pivot
])
def test_inverse_singular_cases(m, cmsis_too):
    status, _, _ = inverse(m)
    assert status == SINGULAR
    if cmsis_too:   # exact zero pivots: the real CMSIS-DSP says so as well
        assert cmsisdsp.arm_mat_inverse_f32(np.float32(m))[0] == SINGULAR


@pytest.mark.parametrize("n", range(2, 7))
def test_inverse_rank_deficient_float32_matrices_are_singular(n):
    """Rank n-1 built three ways in float32; round-off leaves pivots of a few ulps, which a
    zero-pivot test would accept (cmsisdsp does, most of the time)."""
    rng = np.random.default_rng(100 + n)
    cmsis_garbage = 0
    for trial in range(300):
        kind = trial % 3
        if kind == 0:
            a = (rng.standard_normal((n, n - 1)) @ rng.standard_normal((n - 1, n))).astype(np.float32)
        elif kind == 1:
            a = rng.standard_normal((n, n)).astype(np.float32)
            j = int(rng.integers(n))
            others = [i for i in range(n) if i != j]
            a[:, j] = a[:, others] @ rng.standard_normal(n - 1).astype(np.float32)
        else:
            a = rng.standard_normal((n, n)).astype(np.float32)
            i1, i2 = rng.choice(n, 2, replace=False)
            a[i1] = a[i2] * np.float32(rng.uniform(-3, 3))
        status, _, _ = inverse(a)
        assert status == SINGULAR, (trial, a)
        cmsis_garbage += cmsisdsp.arm_mat_inverse_f32(a)[0] == 0
    # documents why the relative test exists; not a claim about cmsisdsp's future versions
    print(f"n={n}: cmsisdsp returned SUCCESS for {cmsis_garbage}/300 rank-deficient matrices")


def test_inverse_identity_permutation_diagonal_exact():
    for n in range(1, 7):
        status, x, src = inverse(np.eye(n))
        assert status == SUCCESS and np.array_equal(x, np.eye(n, dtype=np.float32))
        perm = np.eye(n)[np.random.default_rng(n).permutation(n)]
        status, x, _ = inverse(perm)
        assert status == SUCCESS and np.array_equal(x, perm.T.astype(np.float32))
    # column scaling does not trip the relative pivot test
    status, x, _ = inverse(np.diag([1.0, 1e-30, 4.0]))
    assert status == SUCCESS and np.array_equal(x, np.float32(np.diag([1.0, 1e30, 0.25])))
    status, x, _ = inverse(np.eye(3) * 1e-30)
    assert status == SUCCESS and np.allclose(x, np.eye(3) * 1e30, rtol=1e-6)
    status, x, _ = inverse(np.eye(2) * 3e37)
    assert status == SUCCESS and np.allclose(x, np.eye(2) / 3e37, rtol=1e-6)


def test_inverse_overwrites_source_with_identity():
    a = np.float32([[4, 7, 2], [3, 6, 1], [2, 5, 3]])
    status, x, src = inverse(a)
    assert status == SUCCESS
    assert np.array_equal(src, np.eye(3, dtype=np.float32))   # the documented side effect
    assert residual(a, x) < 1e-5


@pytest.mark.parametrize("n", range(1, 7))
def test_inverse_well_conditioned_against_numpy_and_cmsisdsp(n):
    rng = np.random.default_rng(n)
    for trial in range(200):
        cond_target = 10.0 ** rng.uniform(0, 4)
        a = random_with_cond(rng, n, cond_target) if n > 1 else np.float32([[rng.uniform(0.1, 10)]])
        cond = np.linalg.cond(a.astype(np.float64))
        status, x, _ = inverse(a)
        assert status == SUCCESS, (trial, cond)
        assert residual(a, x) <= 10 * n * cond * EPS
        ref = np.linalg.inv(a.astype(np.float64))
        scale = np.abs(ref).max()
        assert np.abs(x - ref).max() <= 10 * n * cond * EPS * scale
        st_c, theirs = cmsisdsp.arm_mat_inverse_f32(a)
        assert st_c == 0
        assert np.abs(x - theirs).max() <= 20 * n * cond * EPS * scale


def test_inverse_status_against_condition_number():
    """cond <= 1e4: always inverted; cond >= 1e8 (float32 rounding then sets the real
    conditioning): always SINGULAR; in between either, but a success must be accurate."""
    rng = np.random.default_rng(77)
    for n in (2, 3, 4, 6):
        for log_cond in (1, 2, 3, 4, 5, 6, 7, 8, 10):
            for _ in range(60):
                a = random_with_cond(rng, n, 10.0 ** log_cond)
                status, x, _ = inverse(a)
                if log_cond <= 4:
                    assert status == SUCCESS
                if log_cond >= 8:
                    assert status == SINGULAR
                assert status in (SUCCESS, SINGULAR)
                if status == SUCCESS:
                    cond = np.linalg.cond(a.astype(np.float64))
                    assert residual(a, x) <= 10 * n * cond * EPS


@settings(max_examples=400, deadline=None)
@given(dim.flatmap(lambda n: hnp.arrays(np.float32, (n, n), elements=elem)))
def test_inverse_hypothesis(a):
    n = a.shape[0]
    status, x, _ = inverse(a)
    assert status in (SUCCESS, SINGULAR)
    a64 = a.astype(np.float64)
    cond = np.linalg.cond(a64) if np.abs(a64).max() > 0 else np.inf
    if status == SUCCESS:
        assert np.isfinite(x).all()
        assert residual(a, x) <= 10 * n * cond * EPS
    elif np.isfinite(cond) and np.linalg.svd(a64, compute_uv=False).min() > 1e-30 \
            and dynamic_range(a64) <= 1e6:
        # no false alarm on a comfortably invertible matrix (a subnormal-scale one is
        # refused on purpose: its pivots underflow and its inverse would overflow). Known
        # limitation, see arm_mat_inverse_f32.c: the pivot test compares a pivot with rows
        # already divided by their own pivots, so entries spanning more than ~1e6 can be
        # refused although well conditioned, e.g. [[1, 1e-12], [1e-12, 1e-12]]; a matrix that
        # is merely small overall is scaled by a power of two first.
        assert cond > 1e4, cond


def dynamic_range(a) -> float:
    nz = np.abs(a[a != 0])
    return float(nz.max() / nz.min()) if nz.size else 1.0


def test_inverse_known_limitation_is_conservative():
    """The documented false alarm errs on the safe side: SINGULAR, never a wrong inverse."""
    a = np.float32([[1, 1e-12], [1e-12, 1e-12]])
    status, x, _ = inverse(a)
    assert status == SINGULAR or (status == SUCCESS and np.allclose(
        x, np.linalg.inv(a.astype(np.float64)), rtol=1e-5))
    # small overall is no limitation: cond 2.6 at any scale
    for scale in (1e-30, 2.220446e-16, 1e-12, 1e-6, 1.0, 1e6, 1e30):
        a = np.float32([[0, 1], [1, 1]]) * np.float32(scale)
        status, x, _ = inverse(a)
        assert status == SUCCESS, scale
        np.testing.assert_allclose(x, np.linalg.inv(a.astype(np.float64)), rtol=1e-6)
    status, x, _ = inverse([[0, 1], [1, 1]])
    assert status == SUCCESS and np.allclose(x, [[-1, 1], [1, 0]])


def test_inverse_non_finite_input_is_naninf():
    for bad in (np.nan, np.inf, -np.inf):
        a = np.eye(3, dtype=np.float32)
        a[1, 2] = bad
        assert inverse(a)[0] == NANINF


def test_inverse_overflowing_result_is_singular():
    # pivots are normal, but the inverse's off-diagonal term (-b/(a d) ~ 2.5e113) is not
    assert inverse([[2e-38, 1e38], [0, 2e-38]])[0] == SINGULAR
    assert inverse([[1e-30, 1e30], [0, 1e-30]])[0] == SINGULAR


def test_inverse_size_mismatch_aliasing_null():
    A = Mat(np.ones((2, 3)))
    D = Mat.empty(2, 3)
    assert lib.arm_mat_inverse_f32(A.inst, D.inst) == SIZE          # not square
    assert np.all(D.a == SENTINEL)
    S = Mat(np.eye(3))
    for d_shape in ((2, 2), (3, 2), (4, 4)):
        D = Mat.empty(*d_shape)
        assert lib.arm_mat_inverse_f32(S.inst, D.inst) == SIZE
        assert np.all(D.a == SENTINEL)
    assert lib.arm_mat_inverse_f32(S.inst, S.inst) == ARG            # dst = src
    big = Mat.empty(1, 20)
    big.a[0, :4] = [1, 0, 0, 1]
    assert lib.arm_mat_inverse_f32(big.view(0, 2, 2), big.view(2, 2, 2)) == ARG
    assert lib.arm_mat_inverse_f32(big.view(0, 2, 2), big.view(4, 2, 2)) == SUCCESS
    assert lib.arm_mat_inverse_f32(ffi.NULL, S.inst) == ARG
    assert lib.arm_mat_inverse_f32(S.inst, ffi.NULL) == ARG


def test_inverse_tolerance_constant():
    assert lib.ARM_MAT_INVERSE_REL_TOL == 8 * EPS


def test_status_values_are_cmsis():
    assert [lib.ARM_MATH_SUCCESS, lib.ARM_MATH_ARGUMENT_ERROR, lib.ARM_MATH_LENGTH_ERROR,
            lib.ARM_MATH_SIZE_MISMATCH, lib.ARM_MATH_NANINF, lib.ARM_MATH_SINGULAR,
            lib.ARM_MATH_TEST_FAILURE, lib.ARM_MATH_DECOMPOSITION_FAILURE] == list(range(0, -8, -1))
    assert ffi.sizeof("arm_matrix_instance_f32") == ffi.sizeof("void *") * 2
    assert ffi.offsetof("arm_matrix_instance_f32", "numCols") == 2
