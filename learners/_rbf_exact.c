/* The torch kernel of the paper's RBF actor-critic in C, bit for bit: learner.kernel: torch
 * runs these passes where learners/rbf_exact.py found them identical to its torch operations.
 *
 * Each line does what one torch operation of RBFActorCritic's plain path does, in the order
 * and with the roundings ATen's CPU kernels use (compiled without contraction or reordering):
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
 * instruction where the CPU has one, libm's elsewhere (one clone each, picked at load). */
#if defined(__GNUC__) && defined(__x86_64__)
#define FAST_FMA __attribute__((target_clones("fma", "default")))
#else
#define FAST_FMA
#endif

static int64_t ceil_log2(int64_t x) { /* ATen's utils::CeilLog2 */
    if (x <= 2) return 1;
    int64_t bits = 0;
    for (uint64_t y = (uint64_t)(x - 1); y; y >>= 1) bits++;
    return bits;
}

/* SumKernel.cpp's row_sum over ``size`` elements of ``w`` lanes each (element i at x + i w):
 * four interleaved partial sums (ilp), each a multi-level cascade (multi_row_sum). */
static void row_sum(const double *x, int64_t size, int64_t w, double *out) {
    enum { ILP = 4, LEVELS = 4 };
    double acc[LEVELS][ILP][MAX_LANES];
    memset(acc, 0, sizeof(acc));
    const int64_t rows = size / ILP; /* multi_row_sum over [rows, ILP] */
    int64_t power = ceil_log2(rows) / LEVELS;
    if (power < 4) power = 4;
    const int64_t step = (int64_t)1 << power, mask = step - 1;
    int64_t i = 0;
    while (i + step <= rows) {
        for (int64_t j = 0; j < step; ++j, ++i)
            for (int64_t k = 0; k < ILP; k++)
                for (int64_t l = 0; l < w; l++) acc[0][k][l] += x[(i * ILP + k) * w + l];
        for (int64_t j = 1; j < LEVELS; ++j) {
            for (int64_t k = 0; k < ILP; k++)
                for (int64_t l = 0; l < w; l++) {
                    acc[j][k][l] += acc[j - 1][k][l];
                    acc[j - 1][k][l] = 0.0;
                }
            if ((i & (mask << (j * power))) != 0) break;
        }
    }
    for (; i < rows; ++i)
        for (int64_t k = 0; k < ILP; k++)
            for (int64_t l = 0; l < w; l++) acc[0][k][l] += x[(i * ILP + k) * w + l];
    for (int64_t j = 1; j < LEVELS; ++j)
        for (int64_t k = 0; k < ILP; k++)
            for (int64_t l = 0; l < w; l++) acc[0][k][l] += acc[j][k][l];
    for (int64_t r = rows * ILP; r < size; ++r) /* row_sum's tail, into partial sum 0 */
        for (int64_t l = 0; l < w; l++) acc[0][0][l] += x[r * w + l];
    for (int64_t k = 1; k < ILP; k++)
        for (int64_t l = 0; l < w; l++) acc[0][0][l] += acc[0][k][l];
    for (int64_t l = 0; l < w; l++) out[l] = acc[0][0][l];
}

/* x.sum(-1) of one contiguous row of n, as cascade_sum adds it with vectors of ``lanes``. */
static double torch_sum(const double *x, int64_t n, int64_t lanes) {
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

/* phi(x) [K] into out as RBFFeatures.torch_forward computes it: per dimension
 * z = -((x - c) s)^2 over the padded centres (-inf in the padding), exp(z - max z),
 * over its sum; then the outer product, the last dimension fastest. */
static void phi_row(const kernel_t *K, const double *x, double *out) {
    double *p = K->p;
    const int64_t n_max = K->n_max;
    for (int64_t i = 0; i < K->d; i++) {
        const double s = K->grid[4 * i + 1];
        const double *c = K->centres + i * n_max;
        double *z = p + i * n_max, top = -INFINITY;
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
    ((vml_fn)K->vexp)((int)(K->d * n_max), p, p, VML_MODE);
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

/* phi of n rows x [n, d] into out [n, K] (the tests compare it with the torch features). */
void rbf_features(const kernel_t *K, const double *x, int64_t n, double *out) {
    for (int64_t r = 0; r < n; r++) phi_row(K, x + r * K->d, out + r * K->k);
}

/* torch.bmm of [1, n] by [n, 1] below ATen's 400 multiply-adds: in order, unfused. */
static double small_bmm(const double *a, const double *b, int64_t n, int64_t stride) {
    double s = 0.0;
    for (int64_t k = 0; k < n; k++) s += a[k] * b[k * stride];
    return s;
}

/* The act of RBFActorCritic.act: V = phi'w (eq. 2), A = phi'w_a, sigma (noise_std),
 * u = clamp(u_max tanh(A) + sigma n) (eq. 11). Members whose x is the x' of the last update
 * (``cached``) take V and A computed then with the weights after it, as torch's act would
 * from the phi(x') it reuses; the others' phi(x) are computed into ``phi`` [B, K]. */
FAST_FMA void rbf_act(const kernel_t *K, const double *obs, int64_t cached, double *phi,
             const double *noise, double *value, double *sigma, double *u) {
    const int64_t nu = K->nu, d = K->d, nk = K->k;
    for (int64_t b = 0; b < K->b; b++) {
        int same = (int)cached;
        for (int64_t i = 0; same && i < d; i++) same = obs[b * d + i] == K->cache_obs[b * d + i];
        double *ub = u + b * nu;
        if (same) {
            value[b] = K->cache_value[b];
            for (int64_t j = 0; j < nu; j++) ub[j] = K->cache_pre[b * nu + j];
        } else {
            double *row = phi + b * nk;
            phi_row(K, obs + b * d, row);
            value[b] = small_bmm(row, K->w + b * nk, nk, 1);
            for (int64_t j = 0; j < nu; j++) ub[j] = small_bmm(row, K->w_a + b * nk * nu + j, nk, nu);
        }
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

/* The update of RBFActorCritic.update's plain path (one robot per member, no switches):
 * phi(x'), the direction phi - gamma phi' (residual_direction), delta (eq. 6), the critic step
 * (eq. 9, residual_gradient_step) and the actor step (eq. 10, actor_step), in place; then V(x')
 * and A(x') with the new weights for the next act. ``store``: the direction into
 * ``direction`` [B, K]. */
FAST_FMA void rbf_update(const kernel_t *K, const double *phi, const double *next_obs,
                const double *reward, const uint8_t *failed, const double *noise,
                double *next_phi, int64_t store, double *direction, double *delta) {
    const int64_t nu = K->nu, d = K->d, nk = K->k;
    double *dir = K->scratch, *prod = K->scratch + nk;
    for (int64_t b = 0; b < K->b; b++) {
        const double *x = phi + b * nk, *src;
        double *nphi = next_phi + b * nk, *wb = K->w + b * nk, *wa = K->w_a + b * nk * nu;
        phi_row(K, next_obs + b * d, nphi);
        double g = -K->gamma;
        src = nphi;
        if (failed[b] && K->mode == 0) /* (~terminal) * -gamma: V(x') = 0 */
            g = 0.0 * -K->gamma;
        else if (failed[b] && K->mode == 1) /* torch.where(failed, phi(re-initial state), phi') */
            src = K->reinit_phi + (K->reinit_rows > 1 ? b : 0) * nk;
        for (int64_t k = 0; k < nk; k++) {
            dir[k] = fma(g, src[k], x[k]); /* addcmul / sub(alpha = gamma) */
            prod[k] = dir[k] * wb[k];
        }
        if (store) memcpy(direction + b * nk, dir, (size_t)nk * sizeof(double));
        double r = reward[b];
        if (K->penalty != 0.0) /* reward - penalty * failed: a float32 product, as torch's */
            r = r - (double)((float)K->penalty * (float)failed[b]);
        const double dl = r - torch_sum(prod, nk, K->lanes); /* eq. 6 */
        delta[b] = dl;
        const double step = isfinite(dl) ? dl : 0.0; /* nan_to_num(delta, 0, 0, 0) */
        const double c = step * K->critic_lr, a = step * K->actor_lr;
        for (int64_t k = 0; k < nk; k++) wb[k] = fma(c, dir[k], wb[k]); /* eq. 9 */
        for (int64_t j = 0; j < nu; j++) {
            const double t = a * noise[b * nu + j];
            for (int64_t k = 0; k < nk; k++) wa[k * nu + j] = fma(x[k], t, wa[k * nu + j]); /* eq. 10 */
        }
        K->cache_value[b] = small_bmm(nphi, wb, nk, 1);
        for (int64_t j = 0; j < nu; j++) K->cache_pre[b * nu + j] = small_bmm(nphi, wa + j, nk, nu);
        for (int64_t i = 0; i < d; i++) K->cache_obs[b * d + i] = next_obs[b * d + i];
    }
}
