/*
 * Compiled twin of cbf_ompl/fused_step.py: the fused exploratory and exact
 * steering loop of the unicycle (look-ahead control) and the single
 * integrator, with the closed-form box QP optima of cbf_ompl/box_qp.py.
 *
 * Bit-identical to the Python loop. Every quantity is the same IEEE double
 * expression with the same operands in the same order (C, like Python,
 * evaluates a * b * c as (a * b) * c); sin, cos and pow are the C library's,
 * which CPython's math module and float ** call as well; Python's float %
 * and the builtins min/max are written out with their exact semantics.
 * math.hypot is CPython's own correctly rounded algorithm, not the C
 * library's hypot (which differs in the last bit for about 0.3% of
 * arguments), so this file has its own correctly rounded hypot (below).
 * The build disables floating-point contraction and the sin, cos and pow
 * builtins (GCC would merge sin and cos of one angle into a sincos call and
 * turn pow(x, 2) into x * x, which CPython does not do), see setup.py.
 * tests/test_compiled_step.py compares this loop with the Python one for
 * exact equality.
 *
 * No Python API: the module is loaded with ctypes (cbf_ompl/compiled_step.py).
 * QPs the closed forms cannot settle (DAQP's) and the termination condition
 * go through two callbacks.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* 1 solved (u written), 0 infeasible, -1 the Python side raised. */
typedef int (*qp_callback)(int exact, int m, const double *rows, const double *args, double *u);
/* 1 stop, 0 go on, -1 the Python side raised. */
typedef int (*stop_callback)(void);

#define FEAS_TOL 1e-7
#define CALLBACK_ERROR (-1000)

/* ------------------------------------------------------------------ hypot */

/* Error-free product a * b = p + e (Dekker and Veltkamp; no FMA needed). */
static void two_product(double a, double b, double *p, double *e)
{
    const double split = 134217729.0; /* 2^27 + 1 */
    double t, ah, al, bh, bl;
    *p = a * b;
    t = split * a;
    ah = t - (t - a);
    al = a - ah;
    t = split * b;
    bh = t - (t - b);
    bl = b - bh;
    *e = ((ah * bh - *p) + ah * bl + al * bh) + al * bl;
}

/* Error-free sum a + b = s + e (Knuth). */
static void two_sum(double a, double b, double *s, double *e)
{
    double bb;
    *s = a + b;
    bb = *s - a;
    *e = (a - (*s - bb)) + (b - bb);
}

/* Sign (-1, 0, 1) of the exact sum of n <= 8 doubles: Shewchuk's expansion growth with zero elimination. */
static int exact_sum_sign(const double *t, int n)
{
    double e[8], q, lo;
    int m = 0, i, j, k;
    for (i = 0; i < n; i++) {
        q = t[i];
        k = 0;
        for (j = 0; j < m; j++) {
            two_sum(q, e[j], &q, &lo);
            if (lo != 0.0)
                e[k++] = lo;
        }
        if (q != 0.0)
            e[k++] = q;
        m = k;
    }
    /* The components do not overlap and grow in magnitude: the last one has the sum's sign. */
    return m == 0 ? 0 : (e[m - 1] > 0.0 ? 1 : -1);
}

static int odd_mantissa(double r)
{
    uint64_t bits;
    memcpy(&bits, &r, sizeof bits);
    return (int)(bits & 1u);
}

/*
 * sqrt(x^2 + y^2) rounded to nearest, ties to even, as CPython's math.hypot
 * returns it. Both coordinates are scaled by the same power of two (exact)
 * so that the squares neither overflow nor lose bits to underflow; then
 * x^2 = p + e and y^2 = q + f exactly (error-free products). r, the rounded
 * square root of the rounded sum, is within one ulp of the root, and the
 * exact sign of x^2 + y^2 - m^2 for the midpoints m = r +- ulp / 2 (every
 * term of m^2 is a double: r^2 by an error-free product, r * ulp and
 * ulp^2 / 4 because the ulp is a power of two) says which of r and its
 * neighbours is nearest; an exact tie goes to the even one.
 */
static double cr_hypot(double x, double y)
{
    double ax = fabs(x), ay = fabs(y), big, small, hi, lo, p, e, q, f, t, r, rr, re, u, terms[8];
    int ex, sign;
    if (isinf(ax) || isinf(ay))
        return INFINITY;
    if (isnan(ax) || isnan(ay))
        return NAN;
    big = ax > ay ? ax : ay;
    small = ax > ay ? ay : ax;
    if (small == 0.0)
        return big;
    frexp(big, &ex);
    big = ldexp(big, -ex); /* in [0.5, 1) */
    small = ldexp(small, -ex);
    two_product(big, big, &p, &e);
    two_product(small, small, &q, &f);
    two_sum(p, q, &hi, &t);
    lo = t + (e + f);
    two_sum(hi, lo, &hi, &lo);
    r = sqrt(hi);
    two_product(r, r, &rr, &re);
    /*
     * Fast path: root - r = (S - r^2) / (root + r), estimated to within about
     * 2^-100 (hi - rr is exact, the rest are a few roundings of tiny terms);
     * unless that lands within u * 2^-40 of a midpoint, it settles the
     * rounding. r lies in [0.5, 2): its ulp is 2^-53 below 1 and 2^-52 above;
     * at r = 0.5 and r = 1 the neighbours' spacings differ, so those go exact.
     */
    if (r != 0.5 && r != 1.0) {
        double ulp = r < 1.0 ? 0x1p-53 : 0x1p-52, margin = ulp * 0x1p-40;
        double delta = ((hi - rr) - re + lo) / (2.0 * r), ad = fabs(delta);
        if (ad < 0.5 * ulp - margin)
            return ldexp(r, ex);
        if (ad > 0.5 * ulp + margin && ad < 1.5 * ulp - margin)
            return ldexp(delta > 0.0 ? r + ulp : r - ulp, ex);
    }
    terms[0] = p;
    terms[1] = q;
    terms[2] = e;
    terms[3] = f;
    terms[4] = -rr;
    terms[5] = -re;
    u = nextafter(r, INFINITY) - r;
    terms[6] = -r * u;
    terms[7] = -0.25 * u * u;
    sign = exact_sum_sign(terms, 8);
    if (sign > 0 || (sign == 0 && odd_mantissa(r))) {
        r += u;
    } else if (sign < 0) {
        u = r - nextafter(r, 0.0);
        terms[6] = r * u;
        terms[7] = -0.25 * u * u;
        sign = exact_sum_sign(terms, 8);
        if (sign < 0 || (sign == 0 && odd_mantissa(r)))
            r -= u;
    }
    return ldexp(r, ex);
}

/* Python's float %: the result takes the sign of the divisor. */
static double py_mod(double a, double b)
{
    double m = fmod(a, b);
    if (m != 0.0) {
        if ((b < 0.0) != (m < 0.0))
            m += b;
    } else {
        m = copysign(0.0, b);
    }
    return m;
}

static double clip(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }
/* Python's min(a, b) and max(a, b): the first argument unless the second is strictly beyond. */
static double py_min(double a, double b) { return b < a ? b : a; }
static double py_max(double a, double b) { return b > a ? b : a; }

/* ------------------------------------------------------------------ box QP optima */

typedef struct {
    double c, s, lo0, hi0, lo1, hi1;
} frame_t;

typedef struct {
    double p0, p1, d0, d1, t_lo, t_hi;
} segment_t;

static void box_projection(const frame_t *f, double u0, double u1, double *o0, double *o1)
{
    double z0 = clip(f->c * u0 + f->s * u1, f->lo0, f->hi0);
    double z1 = clip(-f->s * u0 + f->c * u1, f->lo1, f->hi1);
    *o0 = f->c * z0 - f->s * z1;
    *o1 = f->s * z0 + f->c * z1;
}

static double edge_minimum(double fixed, double zn_fixed, double zn_free, double l_fixed, double l_free,
                           double beta, double w, double lo, double hi, double *t_out)
{
    double offset = l_fixed * fixed - beta, t, pen, value;
    if (offset + l_free * zn_free <= 0.0) {
        t = zn_free;
    } else {
        t = (zn_free - w * l_free * offset) / (1.0 + w * l_free * l_free);
        if (offset + l_free * t < 0.0 && l_free != 0.0)
            t = -offset / l_free;
    }
    t = clip(t, lo, hi);
    pen = offset + l_free * t;
    value = pow(fixed - zn_fixed, 2.0) + pow(t - zn_free, 2.0) + (pen > 0.0 ? w * pen * pen : 0.0);
    *t_out = t;
    return value;
}

static void box_clf_minimum(const frame_t *f, double un0, double un1, double L0, double L1, double beta, double w,
                            double *o0, double *o1)
{
    double c = f->c, s = f->s;
    double zn0 = c * un0 + s * un1, zn1 = -s * un0 + c * un1;
    double l0 = c * L0 + s * L1, l1 = -s * L0 + c * L1;
    double excess = l0 * zn0 + l1 * zn1 - beta, z0, z1;
    if (excess > 0.0) {
        double k = w * excess / (1.0 + w * (l0 * l0 + l1 * l1));
        z0 = zn0 - k * l0;
        z1 = zn1 - k * l1;
    } else {
        z0 = zn0;
        z1 = zn1;
    }
    if (!(f->lo0 <= z0 && z0 <= f->hi0 && f->lo1 <= z1 && z1 <= f->hi1)) {
        double best_val, best_z0, best_z1, t, val;
        val = edge_minimum(f->lo0, zn0, zn1, l0, l1, beta, w, f->lo1, f->hi1, &t);
        best_val = val;
        best_z0 = f->lo0;
        best_z1 = t;
        val = edge_minimum(f->hi0, zn0, zn1, l0, l1, beta, w, f->lo1, f->hi1, &t);
        if (val < best_val) {
            best_val = val;
            best_z0 = f->hi0;
            best_z1 = t;
        }
        val = edge_minimum(f->lo1, zn1, zn0, l1, l0, beta, w, f->lo0, f->hi0, &t);
        if (val < best_val) {
            best_val = val;
            best_z0 = t;
            best_z1 = f->lo1;
        }
        val = edge_minimum(f->hi1, zn1, zn0, l1, l0, beta, w, f->lo0, f->hi0, &t);
        if (val < best_val) {
            best_val = val;
            best_z0 = t;
            best_z1 = f->hi1;
        }
        z0 = best_z0;
        z1 = best_z1;
    }
    *o0 = c * z0 - s * z1;
    *o1 = s * z0 + c * z1;
}

/* 1 and seg filled if the line a.u = b crosses the box, else 0. */
static int segment(const frame_t *f, double a0, double a1, double b, segment_t *seg)
{
    double c = f->c, s = f->s;
    double al0 = c * a0 + s * a1, al1 = -s * a0 + c * a1;
    double n2 = al0 * al0 + al1 * al1, tiny, t_lo = -INFINITY, t_hi = INFINITY;
    double ps[2], ds[2], los[2], his[2];
    int i;
    if (!(n2 > 0.0))
        return 0;
    ps[0] = al0 * b / n2;
    ps[1] = al1 * b / n2;
    ds[0] = -al1;
    ds[1] = al0;
    los[0] = f->lo0;
    his[0] = f->hi0;
    los[1] = f->lo1;
    his[1] = f->hi1;
    tiny = 1e-12 * sqrt(n2);
    for (i = 0; i < 2; i++) {
        double p = ps[i], d = ds[i], lo = los[i], hi = his[i];
        if (fabs(d) > tiny) {
            double ta = (lo - p) / d, tb = (hi - p) / d;
            t_lo = py_max(t_lo, py_min(ta, tb));
            t_hi = py_min(t_hi, py_max(ta, tb));
        } else if (!(lo - 1e-12 * (1.0 + fabs(lo)) <= p && p <= hi + 1e-12 * (1.0 + fabs(hi)))) {
            return 0;
        }
    }
    if (t_lo > t_hi)
        return 0;
    seg->p0 = ps[0];
    seg->p1 = ps[1];
    seg->d0 = ds[0];
    seg->d1 = ds[1];
    seg->t_lo = t_lo;
    seg->t_hi = t_hi;
    return 1;
}

static void on_segment(const frame_t *f, const segment_t *seg, double t, double *o0, double *o1)
{
    double z0, z1;
    t = clip(t, seg->t_lo, seg->t_hi);
    z0 = clip(seg->p0 + t * seg->d0, f->lo0, f->hi0);
    z1 = clip(seg->p1 + t * seg->d1, f->lo1, f->hi1);
    *o0 = f->c * z0 - f->s * z1;
    *o1 = f->s * z0 + f->c * z1;
}

static int line_projection(const frame_t *f, double u0, double u1, double a0, double a1, double b, double *o0,
                           double *o1)
{
    segment_t seg;
    double zr0, zr1, t;
    if (!segment(f, a0, a1, b, &seg))
        return 0;
    zr0 = f->c * u0 + f->s * u1;
    zr1 = -f->s * u0 + f->c * u1;
    t = ((zr0 - seg.p0) * seg.d0 + (zr1 - seg.p1) * seg.d1) / (seg.d0 * seg.d0 + seg.d1 * seg.d1);
    on_segment(f, &seg, t, o0, o1);
    return 1;
}

static int line_clf_minimum(const frame_t *f, double un0, double un1, double L0, double L1, double beta, double w,
                            double a0, double a1, double b, double *o0, double *o1)
{
    segment_t seg;
    double c = f->c, s = f->s, zn0, zn1, l0, l1, dd, t_free, offset, ld, t;
    if (!segment(f, a0, a1, b, &seg))
        return 0;
    zn0 = c * un0 + s * un1;
    zn1 = -s * un0 + c * un1;
    l0 = c * L0 + s * L1;
    l1 = -s * L0 + c * L1;
    dd = seg.d0 * seg.d0 + seg.d1 * seg.d1;
    t_free = ((zn0 - seg.p0) * seg.d0 + (zn1 - seg.p1) * seg.d1) / dd;
    offset = l0 * seg.p0 + l1 * seg.p1 - beta;
    ld = l0 * seg.d0 + l1 * seg.d1;
    if (offset + ld * t_free <= 0.0) {
        t = t_free;
    } else {
        t = (dd * t_free - w * ld * offset) / (dd + w * ld * ld);
        if (offset + ld * t < 0.0 && ld != 0.0)
            t = -offset / ld;
    }
    on_segment(f, &seg, t, o0, o1);
    return 1;
}

/* ScalarKernel._broken_row: -1 if every row holds, the row's index if exactly one breaks, -2 if more. */
static int broken_row(const double *rows, int m, double u0, double u1)
{
    int found = -1, i;
    for (i = 0; i < m; i++) {
        const double *r = rows + 3 * i;
        if (r[0] * u0 + r[1] * u1 > r[2] + FEAS_TOL * (1.0 + fabs(r[2]))) {
            if (found >= 0)
                return -2;
            found = i;
        }
    }
    return found;
}

/* ScalarKernel._verified without the CLF row (the closed forms' check). */
static int verified(const double *rows, int m, double u0, double u1, int has_box, const double *box)
{
    int i;
    for (i = 0; i < m; i++) {
        const double *r = rows + 3 * i;
        if (r[0] * u0 + r[1] * u1 > r[2] + FEAS_TOL * (1.0 + fabs(r[2])))
            return 0;
    }
    if (has_box) {
        double lo0 = box[0], lo1 = box[1], hi0 = box[2], hi1 = box[3];
        if (!(lo0 - FEAS_TOL * (1.0 + fabs(lo0)) <= u0 && u0 <= hi0 + FEAS_TOL * (1.0 + fabs(hi0)) &&
              lo1 - FEAS_TOL * (1.0 + fabs(lo1)) <= u1 && u1 <= hi1 + FEAS_TOL * (1.0 + fabs(hi1))))
            return 0;
    }
    return 1;
}

/* ------------------------------------------------------------------ the loop */

/* Unicycle._error_s (look-ahead point minus the target's) or the plain position error. */
static void target_error(int look, double x, double y, double c, double s, double d, double tl0, double tl1,
                         double tx, double ty, double *e0, double *e1)
{
    if (look) {
        *e0 = (x + d * c) - tl0;
        *e1 = (y + d * s) - tl1;
    } else {
        *e0 = x - tx;
        *e1 = y - ty;
    }
}

/*
 * dp (doubles) and ip (integers): the parameters in the order in which
 * cbf_ompl/compiled_step.py's run_first_order_compiled fills them (the names
 * are those of fused_step.run_first_order).
 * ell: ne rows of (cx, cy, e11, e12x2, e22, 2 e11, 2 e22, e12x2 / 2, 2 lambda_max);
 * pl: np rows of (n0, n1, b, |n|); h: the start's ne + np barrier values.
 * Writes the accepted states (3 or 2 per row) and inputs (2 per row), and
 * info = (steps taken, status, arc, qp solves). Returns 0, or
 * CALLBACK_ERROR when a callback reported an exception.
 */
int cbf_first_order(const double *dp, const int64_t *ip, const double *ell, const double *pl, const double *h_start,
                    double *out_states, double *out_inputs, double *info, qp_callback qp, stop_callback stop)
{
    const double dt = dp[0], al1 = dp[1], margin = dp[2], d = dp[3];
    const double v_max = dp[4], v_min_neg = dp[5], om_max = dp[6], om_min_neg = dp[7];
    const double a0 = dp[8], a1 = dp[9], b0 = dp[10], b1 = dp[11], mid = dp[12];
    const double tx = dp[13], ty = dp[14], tl0 = dp[15], tl1 = dp[16];
    const double c3 = dp[17], inv_w = dp[18], slack_weight = dp[19];
    const double tolerance = dp[20], arc_limit = dp[21];
    double best = dp[22];
    const double w_lo0 = dp[23], w_lo1 = dp[24], w_hi0 = dp[25], w_hi1 = dp[26];
    const double box[4] = {dp[27], dp[28], dp[29], dp[30]}; /* lo0, lo1, hi0, hi1 */
    frame_t frame;
    double x = dp[35], y = dp[36], th = dp[37], arc = dp[38];
    /* barriers.STRICT_FLOOR and scalar_kernel._PRETEST_BOUND, from Python so that there is one source */
    const double strict_floor = dp[39], pretest_bound = dp[40];
    const int uni = (int)ip[0], exact = (int)ip[1];
    const int64_t steps = ip[2], stall_steps = ip[4], W = ip[5];
    const int64_t max_steps = exact ? ip[3] : ip[2];
    const int max_tries = (int)ip[6], has_box = (int)ip[7], look = (int)ip[8];
    const int ne = (int)ip[9], np_ = (int)ip[10];
    const int64_t stop_every = ip[11] > 0 ? ip[11] : 1;
    int64_t qp_solves = ip[12];
    const int64_t ST_COMPLETED = ip[13], ST_REACHED = ip[14], ST_INFEASIBLE = ip[15], ST_UNSAFE = ip[16];
    const int64_t ST_BUDGET = ip[17], ST_STALLED = ip[18], ST_INTERRUPTED = ip[19], ST_PRUNED = ip[20];
    const int nb = ne + np_, m = nb + (uni ? 4 : 0), nstate = uni ? 3 : 2;
    int64_t status = exact ? ST_BUDGET : ST_COMPLETED, k, last_gain = 0, n_taken = 0;
    double c, s, e0 = 0.0, e1 = 0.0, b00 = 1.0, bcs = 0.0, b11 = 1.0;
    double *work, *rows, *gxs, *gys, *h, *h1, *errs;
    int ret = 0;

    /* rows (3 m), gradients (2 ne), values now and next (2 nb), errors (max_steps) */
    work = (double *)malloc(sizeof(double) * (size_t)(3 * m + 2 * ne + 2 * nb + (W ? max_steps : 0) + 1));
    if (work == NULL)
        return -1;
    rows = work;
    gxs = rows + 3 * m;
    gys = gxs + ne;
    h = gys + ne;
    h1 = h + nb;
    errs = h1 + nb;
    memcpy(h, h_start, sizeof(double) * (size_t)nb);

    frame.lo0 = dp[31];
    frame.hi0 = dp[32];
    frame.lo1 = dp[33];
    frame.hi1 = dp[34];
    if (uni) {
        c = cos(th);
        s = sin(th);
    } else {
        c = 1.0;
        s = 0.0;
    }
    if (exact)
        target_error(look, x, y, c, s, d, tl0, tl1, tx, ty, &e0, &e1);
    for (k = 0; k < max_steps; k++) {
        double ur0, ur1, u0, u1, un0 = 0.0, un1 = 0.0, L0 = 0.0, L1 = 0.0, beta = 0.0;
        double w0, w1, x1 = 0.0, y1 = 0.0, yaw = 0.0;
        int feasible = 1, accepted = 0, attempt, i, j;
        if (stop != NULL && k % stop_every == 0) {
            int r = stop();
            if (r < 0) {
                ret = CALLBACK_ERROR;
                break;
            }
            if (r) {
                status = ST_INTERRUPTED;
                break;
            }
        }
        /* candidate control */
        if (k < steps) {
            double sk = (double)k - mid;
            ur0 = a0 + b0 * sk;
            ur1 = a1 + b1 * sk;
        } else {
            ur0 = ur1 = 0.0;
        }
        if (exact) {
            double V = e0 * e0 + e1 * e1, LfV = 0.0, excess, lam;
            L0 = 2.0 * e0;
            L1 = 2.0 * e1;
            beta = -LfV - c3 * V;
            excess = L0 * un0 + L1 * un1 - beta;
            lam = excess > 0.0 ? 2.0 * excess / (L0 * L0 + L1 * L1 + inv_w) : 0.0;
            u0 = un0 - 0.5 * lam * L0;
            u1 = un1 - 0.5 * lam * L1;
        } else {
            u0 = ur0;
            u1 = ur1;
        }
        /* rows and feasibility */
        if (uni) {
            b00 = c * c;
            bcs = c * s;
            b11 = s * s;
        }
        for (i = 0; i < ne; i++) {
            const double *e = ell + 9 * i;
            double dx = x - e[0], dy = y - e[1];
            double gx = e[5] * dx + e[3] * dy, gy = e[3] * dx + e[6] * dy;
            double r0 = -(gx * b00 + gy * bcs), r1 = -(gx * bcs + gy * b11);
            double rb = margin != 0.0 ? al1 * (h[i] - margin) : al1 * h[i];
            gxs[i] = gx;
            gys[i] = gy;
            rows[3 * i] = r0;
            rows[3 * i + 1] = r1;
            rows[3 * i + 2] = rb;
            if (feasible && r0 * u0 + r1 * u1 > rb)
                feasible = 0;
        }
        for (j = 0; j < np_; j++) {
            const double *p = pl + 4 * j;
            double hv = h[ne + j];
            double r0 = p[0] * b00 + p[1] * bcs, r1 = p[0] * bcs + p[1] * b11;
            double rb = margin != 0.0 ? al1 * (hv - margin) : al1 * hv;
            double *r = rows + 3 * (ne + j);
            r[0] = r0;
            r[1] = r1;
            r[2] = rb;
            if (feasible && r0 * u0 + r1 * u1 > rb)
                feasible = 0;
        }
        if (uni) {
            double nc = -c, ns = -s, r20 = -s / d, r21 = c / d, r30 = s / d, r31 = -c / d;
            double *r = rows + 3 * nb;
            r[0] = c;
            r[1] = s;
            r[2] = v_max;
            r[3] = nc;
            r[4] = ns;
            r[5] = v_min_neg;
            r[6] = r20;
            r[7] = r21;
            r[8] = om_max;
            r[9] = r30;
            r[10] = r31;
            r[11] = om_min_neg;
            if (feasible && (c * u0 + s * u1 > v_max || nc * u0 + ns * u1 > v_min_neg ||
                             r20 * u0 + r21 * u1 > om_max || r30 * u0 + r31 * u1 > om_min_neg))
                feasible = 0;
        }
        if (feasible && has_box && !(box[0] <= u0 && u0 <= box[2] && box[1] <= u1 && u1 <= box[3]))
            feasible = 0;
        if (!feasible) {
            /* ScalarKernel._qp_clf / _qp: the box optimum, then the one broken row's line, then DAQP. */
            double o0, o1;
            int solved = 0, broken;
            qp_solves++;
            frame.c = c;
            frame.s = s;
            if (exact)
                box_clf_minimum(&frame, un0, un1, L0, L1, beta, slack_weight, &o0, &o1);
            else
                box_projection(&frame, ur0, ur1, &o0, &o1);
            broken = broken_row(rows, m, o0, o1);
            if (broken == -1) {
                solved = 1;
            } else if (broken >= 0) {
                const double *r = rows + 3 * broken;
                int ok = exact ? line_clf_minimum(&frame, un0, un1, L0, L1, beta, slack_weight, r[0], r[1], r[2],
                                                  &o0, &o1)
                               : line_projection(&frame, ur0, ur1, r[0], r[1], r[2], &o0, &o1);
                if (ok && verified(rows, m, o0, o1, has_box, box))
                    solved = 1;
            }
            if (!solved) {
                double args[8], u[2];
                int r;
                args[0] = x;
                args[1] = y;
                args[2] = th;
                args[3] = exact ? un0 : ur0;
                args[4] = exact ? un1 : ur1;
                args[5] = L0;
                args[6] = L1;
                args[7] = beta;
                r = qp(exact, m, rows, args, u);
                if (r < 0) {
                    ret = CALLBACK_ERROR;
                    break;
                }
                if (r == 0) {
                    status = ST_INFEASIBLE;
                    break;
                }
                o0 = u[0];
                o1 = u[1];
            }
            u0 = o0;
            u1 = o1;
        }
        /* input, integration, gate */
        if (uni) {
            w0 = c * u0 + s * u1;
            w1 = (-s * u0 + c * u1) / d;
        } else {
            w0 = u0;
            w1 = u1;
        }
        w0 = w0 < w_lo0 ? w_lo0 : (w0 > w_hi0 ? w_hi0 : w0);
        w1 = w1 < w_lo1 ? w_lo1 : (w1 > w_hi1 ? w_hi1 : w1);
        for (attempt = 0; attempt < max_tries; attempt++) {
            double deviation, ddx, ddy, length;
            int curved, passed = 1;
            if (attempt) {
                w0 *= 0.5;
                w1 *= 0.5;
            }
            if (uni) {
                double half = 0.5 * w1 * dt, chord, mid_yaw, ahalf;
                chord = w0 * dt * (half != 0.0 ? sin(half) / half : 1.0);
                mid_yaw = th + half;
                yaw = py_mod(th + w1 * dt + M_PI, 2.0 * M_PI) - M_PI;
                x1 = x + chord * cos(mid_yaw);
                y1 = y + chord * sin(mid_yaw);
                ahalf = fabs(half);
                deviation = ahalf > 0.0 ? fabs(w0) * dt * pow(sin(0.5 * ahalf), 2.0) / ahalf : 0.0;
            } else {
                x1 = x + w0 * dt;
                y1 = y + w1 * dt;
                deviation = 0.0;
            }
            ddx = x1 - x;
            ddy = y1 - y;
            curved = deviation > 0.0;
            length = curved ? cr_hypot(ddx, ddy) : 0.0;
            for (i = 0; i < ne; i++) {
                const double *e = ell + 9 * i;
                double cx = e[0], cy = e[1], e11 = e[2], e12x2 = e[3], e22 = e[4], e12h = e[7], lmax2 = e[8];
                double gx = gxs[i], gy = gys[i], h0 = h[i];
                double dx = x1 - cx, dy = y1 - cy, v1, slope, lin_g, dx0, dy0, quad, lin, sm, inner, seg_min;
                v1 = e11 * dx * dx + e12x2 * dx * dy + e22 * dy * dy - 1.0;
                if (!(v1 > strict_floor)) {
                    passed = 0;
                    break;
                }
                h1[i] = v1;
                slope = curved ? (cr_hypot(gx, gy) + lmax2 * length) * deviation : 0.0;
                lin_g = gx * ddx + gy * ddy;
                if (h0 + (lin_g < 0.0 ? lin_g : 0.0) - slope > pretest_bound)
                    continue;
                dx0 = x - cx;
                dy0 = y - cy;
                quad = e11 * ddx * ddx + e12x2 * ddx * ddy + e22 * ddy * ddy;
                lin = e11 * dx0 * ddx + e12h * (dx0 * ddy + dy0 * ddx) + e22 * dy0 * ddy;
                sm = quad > 0.0 ? -lin / quad : 0.0;
                sm = sm < 0.0 ? 0.0 : (sm > 1.0 ? 1.0 : sm);
                dx = (x + sm * ddx) - cx;
                dy = (y + sm * ddy) - cy;
                inner = e11 * dx * dx + e12x2 * dx * dy + e22 * dy * dy - 1.0;
                seg_min = h0;
                if (v1 < seg_min)
                    seg_min = v1;
                if (inner < seg_min)
                    seg_min = inner;
                if (!(seg_min - slope > strict_floor)) {
                    passed = 0;
                    break;
                }
            }
            if (!passed)
                continue;
            for (j = 0; j < np_; j++) {
                const double *p = pl + 4 * j;
                double v1 = p[2] - (x1 * p[0] + y1 * p[1]);
                if (!(v1 >= 0.0)) {
                    passed = 0;
                    break;
                }
                if (curved) {
                    double h0 = h[ne + j];
                    if (!((v1 < h0 ? v1 : h0) - p[3] * deviation >= 0.0)) {
                        passed = 0;
                        break;
                    }
                }
                h1[ne + j] = v1;
            }
            if (passed) {
                accepted = 1;
                break;
            }
        }
        if (!accepted) {
            status = ST_UNSAFE;
            break;
        }
        out_states[nstate * n_taken] = x1;
        out_states[nstate * n_taken + 1] = y1;
        if (uni)
            out_states[nstate * n_taken + 2] = yaw;
        out_inputs[2 * n_taken] = w0;
        out_inputs[2 * n_taken + 1] = w1;
        n_taken++;
        arc += cr_hypot(x1 - x, y1 - y);
        memcpy(h, h1, sizeof(double) * (size_t)nb);
        x = x1;
        y = y1;
        if (uni) {
            th = yaw;
            c = cos(th);
            s = sin(th);
        }
        if (!exact)
            continue;
        /* exact steering's termination rules */
        if (arc + cr_hypot(x - tx, y - ty) >= arc_limit) {
            status = ST_PRUNED;
            break;
        }
        {
            double err;
            target_error(look, x, y, c, s, d, tl0, tl1, tx, ty, &e0, &e1);
            err = cr_hypot(e0, e1);
            if (err < best * (1.0 - 1e-3))
                last_gain = k;
            if (err < best)
                best = err;
            if (err <= tolerance) {
                status = ST_REACHED;
                break;
            }
            if (k + 1 >= max_steps) {
                status = ST_BUDGET;
                break;
            }
            if (k >= steps && k - last_gain >= stall_steps) {
                status = ST_STALLED;
                break;
            }
            if (W) {
                errs[k] = err;
                if (k >= steps && k >= W &&
                    (errs[k - W] - err) * (double)(max_steps - 1 - k) < (double)W * (err - tolerance)) {
                    status = ST_STALLED;
                    break;
                }
            }
        }
    }
    info[0] = (double)n_taken;
    info[1] = (double)status;
    info[2] = arc;
    info[3] = (double)qp_solves;
    free(work);
    return ret;
}

/* For tests: this file's hypot on n pairs. */
void cbf_hypot(const double *x, const double *y, double *out, int64_t n)
{
    int64_t i;
    for (i = 0; i < n; i++)
        out[i] = cr_hypot(x[i], y[i]);
}
