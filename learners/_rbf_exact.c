/* The torch kernel of the paper's RBF actor-critic in C, bit for bit: learner.kernel: torch
 * runs these passes where learners/rbf_exact.py found them identical to its torch operations.
 *
 * Each line does what one torch operation of RBFActorCritic's act and update does (its plain
 * path and _robust_steps, one robot per member), in the order and with the roundings ATen's
 * CPU kernels use (compiled without contraction or reordering):
 * - a*b + c where ATen's kernels fuse it (addcmul, add/sub with alpha, rsub): fma();
 * - the small bmm of V = phi'w and A = phi'w_a: a sequential sum, unfused, as
 *   baddbmm_cpu_kernel does below 400 multiply-adds;
 * - sum(-1): cascade_sum's contiguous inner reduction (torch_sum below);
 * - exp and tanh: MKL's vmdExp and vmdTanh in high accuracy, the functions torch's vml calls,
 *   through the pointers its library exports.
 * The struct, the module and the fused build's passes are in _rbf_fused.c.
 */
#define RBF_EXACT 1
#include "_rbf_fused.c"

typedef void (*vml_fn)(int n, const double *a, double *r, int64_t mode);
#define VML_MODE (0x2 | 0x140000 | 0x100) /* VML_HA | VML_FTZDAZ_OFF | VML_ERRMODE_IGNORE */
#define MAX_LANES 16
/* fma() is exact by definition, so every implementation gives the same bits: the FMA
 * instruction where the CPU has one (with AVX2 for the elementwise loops, whose lanes are
 * independent), libm's elsewhere; one clone of each entry point, picked at load. The helpers
 * are inlined into both. */
#if defined(__GNUC__) && defined(__x86_64__)
#define FAST_FMA __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define FAST_FMA
#endif
#define INLINE static inline __attribute__((always_inline))

INLINE int64_t ceil_log2(int64_t x) { /* ATen's utils::CeilLog2 */
    if (x <= 2) return 1;
    int64_t bits = 0;
    for (uint64_t y = (uint64_t)(x - 1); y; y >>= 1) bits++;
    return bits;
}

/* SumKernel.cpp's row_sum over ``size`` elements of ``w`` lanes each (element i at x + i w):
 * four interleaved partial sums (ilp), each a multi-level cascade (multi_row_sum). One level
 * holds the four partial sums' lanes side by side, ``span`` numbers, each added on its own. */
INLINE void row_sum(const double *x, int64_t size, int64_t w, double *out) {
    enum { ILP = 4, LEVELS = 4 };
    double acc[LEVELS][ILP * MAX_LANES];
    const int64_t rows = size / ILP, span = ILP * w; /* multi_row_sum over [rows, ILP] */
    int64_t power = ceil_log2(rows) / LEVELS;
    if (power < 4) power = 4;
    const int64_t step = (int64_t)1 << power, mask = step - 1;
    int64_t i = 0;
    if (rows == 0) { /* only the tail: 0 + each element in turn, then the +0.0 of the levels */
        for (int64_t l = 0; l < w; l++) {
            double t = 0.0;
            for (int64_t r = 0; r < size; ++r) t += x[r * w + l];
            out[l] = t + 0.0;
        }
        return;
    }
    for (int64_t m = 0; m < span; m++) acc[0][m] = 0.0;
    if (rows < step) { /* no level fills: the upper levels stay 0 and add +0.0 at the end */
        for (; i < rows; ++i)
            for (int64_t m = 0; m < span; m++) acc[0][m] += x[i * span + m];
        for (int64_t m = 0; m < span; m++) acc[0][m] += 0.0; /* (thrice: the same) */
    } else {
        for (int64_t j = 1; j < LEVELS; j++)
            for (int64_t m = 0; m < span; m++) acc[j][m] = 0.0;
        while (i + step <= rows) {
            for (int64_t j = 0; j < step; ++j, ++i)
                for (int64_t m = 0; m < span; m++) acc[0][m] += x[i * span + m];
            for (int64_t j = 1; j < LEVELS; ++j) {
                for (int64_t m = 0; m < span; m++) {
                    acc[j][m] += acc[j - 1][m];
                    acc[j - 1][m] = 0.0;
                }
                if ((i & (mask << (j * power))) != 0) break;
            }
        }
        for (; i < rows; ++i)
            for (int64_t m = 0; m < span; m++) acc[0][m] += x[i * span + m];
        for (int64_t j = 1; j < LEVELS; ++j)
            for (int64_t m = 0; m < span; m++) acc[0][m] += acc[j][m];
    }
    for (int64_t r = rows * ILP; r < size; ++r) /* row_sum's tail, into partial sum 0 */
        for (int64_t l = 0; l < w; l++) acc[0][l] += x[r * w + l];
    for (int64_t k = 1; k < ILP; k++)
        for (int64_t l = 0; l < w; l++) acc[0][l] += acc[0][k * w + l];
    for (int64_t l = 0; l < w; l++) out[l] = acc[0][l];
}

/* x.sum(-1) of one contiguous row of n, as cascade_sum adds it with vectors of ``lanes``. */
INLINE double torch_sum(const double *x, int64_t n, int64_t lanes) {
    double total = 0.0;
    if (n >= lanes) { /* vectorized_inner_sum: the whole vectors, the tail, then the lanes */
        double part[MAX_LANES];
        const int64_t vectors = n / lanes;
        row_sum(x, vectors, lanes, part);
        for (int64_t k = vectors * lanes; k < n; ++k) total += x[k];
        for (int64_t l = 0; l < lanes; l++) total += part[l];
    } else { /* scalar_inner_sum */
        row_sum(x, n, 1, &total);
    }
    return 0.0 + total; /* accumulated into the zero-filled output */
}

/* RBFFeatures.torch_forward's logits of one row x into z [d, n_max]: per dimension
 * -((x - c) s)^2 over the padded centres (-inf in the padding), less their max. */
INLINE void phi_logits(const kernel_t *K, const double *x, double *z) {
    const int64_t n_max = K->n_max;
    for (int64_t i = 0; i < K->d; i++, z += n_max) {
        const double s = K->grid[4 * i + 1], *c = K->centres + i * n_max;
        double top = -INFINITY;
        for (int64_t j = 0; j < n_max; j++) {
            double e = -INFINITY;
            if (j < K->counts[i]) {
                e = (x[i] - c[j]) * s;
                e = -(e * e);
            }
            z[j] = e;
            if (j == 0 || (!isnan(top) && (isnan(e) || e > top))) top = e; /* amax: NaN wins */
        }
        for (int64_t j = 0; j < n_max; j++) z[j] = z[j] - top;
    }
}

/* phi [K] into out from p = exp(logits) [d, n_max]: each dimension over its sum, then their
 * outer product, the last dimension fastest. */
INLINE void phi_finish(const kernel_t *K, double *p, double *out) {
    const int64_t n_max = K->n_max;
    for (int64_t i = 0; i < K->d; i++) {
        double *pi = p + i * n_max;
        const double total = torch_sum(pi, n_max, K->lanes);
        for (int64_t j = 0; j < n_max; j++) pi[j] = pi[j] / total;
    }
    int64_t n = K->counts[0];
    for (int64_t j = 0; j < n; j++) out[j] = p[j];
    for (int64_t i = 1; i < K->d; i++) { /* from the back: new[j m + l] = old[j] p_l */
        const int64_t m = K->counts[i];
        const double *pi = p + i * n_max;
        for (int64_t j = n - 1; j >= 0; j--) {
            const double f = out[j];
            for (int64_t l = 0; l < m; l++) out[j * m + l] = f * pi[l];
        }
        n *= m;
    }
}

/* exp of the logits of the rows x [n, d] whose ``use`` is nonzero (all if use is NULL), in
 * one call, as torch takes them (elementwise: the same bits); [m, d, n_max] in the scratch. */
INLINE double *phi_exps(const kernel_t *K, const double *x, int64_t n, const uint8_t *use) {
    const int64_t width = K->d * K->n_max;
    double *z = K->scratch + 2 * K->k; /* [n, d, n_max], the used rows one after the other */
    int64_t m = 0;
    for (int64_t r = 0; r < n; r++)
        if (!use || use[r]) phi_logits(K, x + r * K->d, z + (m++) * width);
    ((vml_fn)K->vexp)((int)(m * width), z, z, VML_MODE);
    return z;
}

/* phi of the rows x [n, d] whose ``use`` is nonzero (all if use is NULL) into out [n, K]. */
INLINE void phi_rows(const kernel_t *K, const double *x, int64_t n, const uint8_t *use,
                     double *out) {
    const int64_t width = K->d * K->n_max;
    double *z = phi_exps(K, x, n, use);
    int64_t m = 0;
    for (int64_t r = 0; r < n; r++)
        if (!use || use[r]) phi_finish(K, z + (m++) * width, out + r * K->k);
}

/* phi of n rows x [n, d] into out [n, K] (the tests compare it with the torch features). */
void rbf_features(const kernel_t *K, const double *x, int64_t n, double *out) {
    for (int64_t r = 0; r < n; r += K->b) /* the scratch holds B rows */
        phi_rows(K, x + r * K->d, n - r < K->b ? n - r : K->b, NULL, out + r * K->k);
}

/* torch.bmm of [1, n] by [n, 1] below ATen's 400 multiply-adds, in order, unfused: for the
 * ``count`` <= GROUP members whose rows are a[c] and columns b[c] (stride apart), into out[c].
 * Each sum is a chain of n dependent adds; taking GROUP chains side by side keeps the adder
 * busy without changing any chain's order. */
#define GROUP 8
INLINE void small_bmm(int64_t count, const double *const *a, const double *const *b,
                      int64_t n, int64_t stride, double *out) {
    double s[GROUP] = {0.0};
    if (count == GROUP) { /* the common case, unrolled by the compiler */
        for (int64_t k = 0; k < n; k++)
            for (int64_t c = 0; c < GROUP; c++) s[c] += a[c][k] * b[c][k * stride];
    } else {
        for (int64_t k = 0; k < n; k++)
            for (int64_t c = 0; c < count; c++) s[c] += a[c][k] * b[c][k * stride];
    }
    for (int64_t c = 0; c < count; c++) out[c] = s[c];
}

/* V = phi w and A = phi w_a (cache: their copies for the next act) of the members in
 * ``members`` [n], their phi rows in phi [B, K]. */
INLINE void values(const kernel_t *K, const int64_t *members, int64_t n, const double *phi,
                   double *value, double *pre) {
    const int64_t nk = K->k, nu = K->nu;
    const double *a[GROUP], *b[GROUP];
    double out[GROUP];
    for (int64_t g = 0; g < n; g += GROUP) {
        const int64_t count = n - g < GROUP ? n - g : GROUP;
        for (int64_t c = 0; c < count; c++) {
            a[c] = phi + members[g + c] * nk;
            b[c] = K->w + members[g + c] * nk;
        }
        if (nu == 1 && count == GROUP) { /* one pass over phi for both: 2 GROUP chains */
            double sv[GROUP] = {0.0}, sp[GROUP] = {0.0};
            const double *wa[GROUP];
            for (int64_t c = 0; c < GROUP; c++) wa[c] = K->w_a + members[g + c] * nk;
            for (int64_t k = 0; k < nk; k++)
                for (int64_t c = 0; c < GROUP; c++) {
                    sv[c] += a[c][k] * b[c][k];
                    sp[c] += a[c][k] * wa[c][k];
                }
            for (int64_t c = 0; c < GROUP; c++) {
                value[members[g + c]] = sv[c];
                pre[members[g + c]] = sp[c];
            }
            continue;
        }
        small_bmm(count, a, b, nk, 1, out);
        for (int64_t c = 0; c < count; c++) value[members[g + c]] = out[c];
        for (int64_t j = 0; j < nu; j++) {
            for (int64_t c = 0; c < count; c++) b[c] = K->w_a + members[g + c] * nk * nu + j;
            small_bmm(count, a, b, nk, nu, out);
            for (int64_t c = 0; c < count; c++) pre[members[g + c] * nu + j] = out[c];
        }
    }
}

/* The act of RBFActorCritic.act: V = phi'w (eq. 2), A = phi'w_a, sigma (noise_std),
 * u = clamp(u_max tanh(A) + sigma n) (eq. 11). Members whose x is the x' of the last update
 * (``cached``) take V and A computed then with the weights after it, as torch's act would
 * from the phi(x') it reuses; the others' phi(x) are computed into ``phi`` [B, K]. */
FAST_FMA void rbf_act(const kernel_t *K, const double *obs, int64_t cached, double *phi,
             const double *noise, double *value, double *sigma, double *u) {
    const int64_t nu = K->nu, d = K->d, nk = K->k;
    uint8_t *fresh = K->fresh; /* [B]: the members whose x is not the cached x' */
    for (int64_t b = 0; b < K->b; b++) {
        int same = (int)cached;
        for (int64_t i = 0; same && i < d; i++) same = obs[b * d + i] == K->cache_obs[b * d + i];
        fresh[b] = !same;
    }
    phi_rows(K, obs, K->b, fresh, phi);
    int64_t *members = K->members, n = 0;
    for (int64_t b = 0; b < K->b; b++) {
        if (fresh[b]) {
            members[n++] = b;
            continue;
        }
        value[b] = K->cache_value[b];
        for (int64_t j = 0; j < nu; j++) u[b * nu + j] = K->cache_pre[b * nu + j];
    }
    values(K, members, n, phi, value, u); /* u holds A until the tanh */
    for (int64_t b = 0; b < K->b; b++) {
        double s = fma(-K->alpha, value[b], 1.0); /* rsub(V, 1, alpha = 1/V_max) */
        if (s < K->floor_) s = K->floor_;       /* clamp_: NaN stays NaN */
        if (s > 1.0) s = 1.0;
        sigma[b] = s * K->sigma0;
    }
    ((vml_fn)K->vtanh)((int)(K->b * nu), u, u, VML_MODE);
    for (int64_t b = 0; b < K->b; b++)
        for (int64_t j = 0; j < nu; j++) {
            double a = fma(sigma[b], noise[b * nu + j], u[b * nu + j] * K->u_max); /* eq. 11 */
            if (K->clip) {
                if (a < -K->u_max) a = -K->u_max;
                if (a > K->u_max) a = K->u_max;
            }
            u[b * nu + j] = a;
        }
}

/* The update of RBFActorCritic.update, one robot per member: phi(x'), the direction
 * phi - gamma phi' (residual_direction), delta (eq. 6), the critic step (eq. 9) and the actor
 * step (eq. 10) in place, as its plain path or, with any switch, as _robust_steps (normalized
 * eta, critic and actor traces, the tanh gradient); then V(x') and A(x') with the new weights
 * for the next act. ``store``: the direction into ``direction`` [B, K]. */
FAST_FMA void rbf_update(const kernel_t *K, const double *phi, const double *next_obs,
                         const double *reward, const uint8_t *failed, const double *noise,
                         double *next_phi, int64_t store, double *direction, double *delta) {
    const int64_t nu = K->nu, d = K->d, nk = K->k;
    const int robust = K->normalized || K->critic_decay >= 0 || K->actor_decay >= 0
                       || K->tanh_gradient;
    double *dir = K->scratch, *prod = K->scratch + nk;
    double *tanh_pre = K->scratch + 2 * nk + K->b * d * K->n_max; /* [B, nu] */
    if (K->tanh_gradient) { /* tanh(A(x)) with w_a before this step (the critic's leaves it) */
        for (int64_t b = 0; b < K->b; b++) K->members[b] = b;
        values(K, K->members, K->b, phi, tanh_pre + K->b * nu, tanh_pre);
        ((vml_fn)K->vtanh)((int)(K->b * nu), tanh_pre, tanh_pre, VML_MODE);
    }
    const double *z = phi_exps(K, next_obs, K->b, NULL);
    /* a group of members at a time, phi(x') to V(x'), while their rows are in cache */
    for (int64_t g = 0; g < K->b; g += GROUP) {
        const int64_t count = K->b - g < GROUP ? K->b - g : GROUP;
        for (int64_t b = g; b < g + count; b++) {
            const double *x = phi + b * nk, *src;
            double *nphi = next_phi + b * nk, *wb = K->w + b * nk, *wa = K->w_a + b * nk * nu;
            phi_finish(K, (double *)z + b * d * K->n_max, nphi);
            double gm = -K->gamma;
            src = nphi;
            if (failed[b] && K->mode == 0) /* (~terminal) * -gamma: V(x') = 0 */
                gm = 0.0 * -K->gamma;
            else if (failed[b] && K->mode == 1) /* torch.where(failed, phi(re-init), phi') */
                src = K->reinit_phi + (K->reinit_rows > 1 ? b : 0) * nk;
            for (int64_t k = 0; k < nk; k++) {
                dir[k] = fma(gm, src[k], x[k]); /* addcmul / sub(alpha = gamma) */
                prod[k] = dir[k] * wb[k];
            }
            if (store) memcpy(direction + b * nk, dir, (size_t)nk * sizeof(double));
            double r = reward[b];
            if (K->penalty != 0.0) /* reward - penalty * failed: a float32 product, as torch's */
                r = r - (double)((float)K->penalty * (float)failed[b]);
            const double dl = r - torch_sum(prod, nk, K->lanes); /* eq. 6 */
            delta[b] = dl;
            const double step = isfinite(dl) ? dl : 0.0; /* nan_to_num(delta, 0, 0, 0) */
            double c = step * K->critic_lr; /* residual_gradient_step */
            if (K->normalized) { /* critic_lr / (dir . dir).clamp_min(1e-12): reciprocal, times */
                for (int64_t k = 0; k < nk; k++) prod[k] = dir[k] * dir[k];
                double sq = torch_sum(prod, nk, K->lanes);
                if (sq < 1e-12) sq = 1e-12; /* clamp_min: NaN stays NaN */
                c = dl * ((1.0 / sq) * K->critic_lr);
                c = isfinite(c) ? c : 0.0;
            } else if (robust) { /* nan_to_num(delta * critic_lr) */
                c = dl * K->critic_lr;
                c = isfinite(c) ? c : 0.0;
            }
            const double *cd = dir;
            if (K->critic_decay >= 0) { /* z <- gamma lambda z + (phi - gamma phi') */
                double *zc = K->critic_trace + b * nk;
                for (int64_t k = 0; k < nk; k++) zc[k] = zc[k] * K->critic_decay + dir[k];
                cd = zc;
            }
            for (int64_t k = 0; k < nk; k++) wb[k] = fma(c, cd[k], wb[k]); /* eq. 9 */
            const double a = step * K->actor_lr;
            for (int64_t j = 0; j < nu; j++) {
                double n = noise[b * nu + j];
                if (K->tanh_gradient) { /* n u_max (1 - tanh^2 A) */
                    const double t = tanh_pre[b * nu + j];
                    n = n * (K->u_max * (1.0 - t * t));
                }
                if (K->actor_decay >= 0) { /* z_a <- gamma lambda_A z_a + n phi; w_a += z_a a */
                    double *za = K->actor_trace + b * nk * nu;
                    for (int64_t k = 0; k < nk; k++) {
                        const int64_t i = k * nu + j;
                        za[i] = fma(x[k], n, za[i] * K->actor_decay);
                        wa[i] = wa[i] + za[i] * a; /* eq. 10 along the trace */
                    }
                } else if (nu == 1) { /* contiguous: one vector loop */
                    const double t = a * n;
                    for (int64_t k = 0; k < nk; k++) wa[k] = fma(x[k], t, wa[k]); /* eq. 10 */
                } else {
                    const double t = a * n;
                    for (int64_t k = 0; k < nk; k++) wa[k * nu + j] = fma(x[k], t, wa[k * nu + j]);
                }
            }
            if (failed[b] && K->critic_decay >= 0) /* a failure ends the traces' trajectory */
                memset(K->critic_trace + b * nk, 0, (size_t)nk * sizeof(double));
            if (failed[b] && K->actor_decay >= 0)
                memset(K->actor_trace + b * nk * nu, 0, (size_t)(nk * nu) * sizeof(double));
            for (int64_t i = 0; i < d; i++) K->cache_obs[b * d + i] = next_obs[b * d + i];
            K->members[b - g] = b;
        }
        values(K, K->members, count, next_phi, K->cache_value, K->cache_pre);
    }
}

#include "_rbf_module.h"
