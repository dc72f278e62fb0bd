/* The compiled passes of learner.kernel: fused: phi, the act (eq. 2, 11) and the update
 * (eq. 6, 9, 10) of the paper's RBF actor-critic, one member after the other.
 *
 * Built with -fassociative-math: the same equations as the torch kernel (the reference), its
 * sums in another order, so equal to it to a tolerance and not bit for bit
 * (tests/learners/test_rbf_fused.py).
 *
 * Built with the package (setup.py, an optional extension): loading it costs a millisecond,
 * where a JIT's cache costs a process ~0.4 s. ctypes fills the struct (learners/
 * rbf_fused_kernels.py); a step's two passes are the module's act and update (at the end).
 * kernel_t holds what stays between steps; its layout is mirrored by rbf_fused_kernels.Kernel:
 * the pointers, then the 64-bit integers, then the doubles (no padding anywhere).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

typedef struct {
    const double *grid;       /* [d, 4]: per dimension c_0, s, alpha = s h, G = exp(-2 alpha^2) */
    const int64_t *counts;    /* [d]: centres per dimension */
    double *p;                /* [d, n_max]: scratch, one normalised 1-D Gaussian per row */
    double *cache_obs;        /* [B, d]: x' of the last update */
    double *cache_value;      /* [B]: V(x') with the weights after it */
    double *cache_pre;        /* [B, nu]: A(x') likewise */
    double *w;                /* [B, K]: critic weights */
    double *w_a;              /* [B, K, nu]: actor weights */
    const double *reinit_phi; /* [R, K]: phi of the re-initial state (R = 1 or B) */
    double *critic_trace;     /* [B, K], or NULL: no critic trace */
    double *actor_trace;      /* [B, K nu], or NULL: no actor trace */
    double *gain;             /* [nu]: scratch, the actor step's n (times the tanh gradient) */
    int64_t b, d, k, nu, n_max, reinit_rows;
    int64_t clip, mode, normalized, tanh_gradient;
    double sigma0, v_max, floor_, u_max, gamma, critic_lr, actor_lr, penalty;
    double critic_decay, actor_decay, alpha;
} kernel_t;


/* phi(x) [K] into out: one normalised 1-D Gaussian per dimension, then their outer product,
 * the last dimension fastest (sec. III). On dimension i the centres are c_j = c_0 + j h and
 * z_j = s (x - c_j) = t - j alpha, so a_{j+1} / a_j = exp(2 alpha z_j - alpha^2), each ratio
 * the one before times G: from the nearest centre (a = 1, the softmax's shift) outwards every
 * ratio is <= 1, and a dimension costs 2 exponentials. NaN or inf in: NaN out. */
static void phi_row(const kernel_t *K, const double *x, double *out) {
    double *p = K->p;
    for (int64_t i = 0; i < K->d; i++) {
        const double c0 = K->grid[4 * i], s = K->grid[4 * i + 1];
        const double alpha = K->grid[4 * i + 2], g = K->grid[4 * i + 3];
        const int64_t n = K->counts[i];
        double *pi = p + i * K->n_max;
        const double t = (x[i] - c0) * s;
        if (!isfinite(t)) {
            for (int64_t j = 0; j < n; j++) pi[j] = NAN;
            continue;
        }
        const double top = fmin(fmax(nearbyint(t / alpha), 0.0), (double)(n - 1));
        const int64_t near = (int64_t)top; /* the nearest centre */
        const double z = t - (double)near * alpha;
        double total = 1.0, e = 1.0, r = exp(2.0 * alpha * z - alpha * alpha);
        pi[near] = 1.0;
        for (int64_t j = near + 1; j < n; j++) { /* upwards */
            e *= r;
            r *= g;
            pi[j] = e;
            total += e;
        }
        e = 1.0;
        r = exp(-2.0 * alpha * z - alpha * alpha);
        for (int64_t j = near - 1; j >= 0; j--) { /* downwards */
            e *= r;
            r *= g;
            pi[j] = e;
            total += e;
        }
        const double inv = 1.0 / total;
        for (int64_t j = 0; j < n; j++) pi[j] *= inv;
    }
    int64_t n = K->counts[0];
    for (int64_t j = 0; j < n; j++) out[j] = p[j];
    for (int64_t i = 1; i < K->d; i++) { /* expand in place from the back: new[j m + l] = old[j] p_l */
        const int64_t m = K->counts[i];
        const double *pi = p + i * K->n_max;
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

static double dot(const double *a, const double *b, int64_t n) {
    double s = 0.0;
    for (int64_t k = 0; k < n; k++) s += a[k] * b[k];
    return s;
}

/* V = phi'w (eq. 2), A = phi'w_a, sigma from V (sec. I-C), u = u_max tanh(A) + sigma n
 * (eq. 11). A member whose x equals the x' of the last update (``cached``) takes phi, V and A
 * from it; the others' phi(x) are computed into ``phi`` [B, K]. */
void rbf_act(const kernel_t *K, const double *obs, int64_t cached, double *phi,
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
            const double *wa = K->w_a + b * nk * nu;
            phi_row(K, obs + b * d, row);
            value[b] = dot(row, K->w + b * nk, nk);
            for (int64_t j = 0; j < nu; j++) {
                double a = 0.0;
                for (int64_t k = 0; k < nk; k++) a += row[k] * wa[k * nu + j];
                ub[j] = a;
            }
        }
        double s = 1.0 - value[b] / K->v_max; /* sigma0 clip(1 - V/V_max, floor, 1); NaN stays */
        if (s < K->floor_) s = K->floor_;
        if (s > 1.0) s = 1.0;
        sigma[b] = K->sigma0 * s;
        for (int64_t j = 0; j < nu; j++) {
            double a = K->u_max * tanh(ub[j]) + sigma[b] * noise[b * nu + j]; /* eq. 11 */
            if (K->clip) {
                if (a > K->u_max) a = K->u_max;
                if (a < -K->u_max) a = -K->u_max;
            }
            ub[j] = a;
        }
    }
}

/* phi(x'), delta (eq. 6), w += eta delta (phi - gamma phi') (eq. 9), w_a += eta_A delta n phi
 * (eq. 10), in place; then V(x') and A(x') with the new weights into the cache the next act
 * reads. ``store``: also write phi - gamma phi' into ``direction`` [B, K]. The switches, as in
 * RBFActorCritic._robust_steps: normalized eta / |phi - gamma phi'|^2; a critic trace
 * z <- gamma lambda z + (phi - gamma phi') (critic_decay >= 0; < 0: none); an actor trace
 * z_a <- gamma lambda_A z_a + n phi (actor_decay); the tanh gradient n u_max (1 - tanh^2 A(x));
 * traces are zeroed after a failure's step. */
void rbf_update(const kernel_t *K, const double *phi, const double *next_obs,
                const double *reward, const uint8_t *failed, const double *noise,
                double *next_phi, int64_t store, double *direction, double *delta) {
    const int64_t nu = K->nu, d = K->d, nk = K->k;
    const int plain = nu == 1 && !K->normalized && K->critic_decay < 0 && K->actor_decay < 0
                      && !K->tanh_gradient;
    double *gain = K->gain;
    for (int64_t b = 0; b < K->b; b++) {
        const double *x = phi + b * nk, *src;
        double *nphi = next_phi + b * nk, *wb = K->w + b * nk, *wa = K->w_a + b * nk * nu;
        phi_row(K, next_obs + b * d, nphi);
        double g = K->gamma; /* the direction is phi - g src */
        src = nphi;
        if (failed[b] && K->mode == 0) { /* V(x') = 0 at a failure */
            src = x;
            g = 0.0;
        } else if (failed[b] && K->mode == 1) { /* V(x') = V(re-initial state) */
            src = K->reinit_phi + (K->reinit_rows > 1 ? b : 0) * nk;
        }
        double dt = 0.0, square = 0.0;
        if (K->normalized) {
            for (int64_t k = 0; k < nk; k++) {
                const double e = x[k] - g * src[k];
                dt += e * wb[k];
                square += e * e;
            }
        } else {
            for (int64_t k = 0; k < nk; k++) dt += (x[k] - g * src[k]) * wb[k];
        }
        if (store)
            for (int64_t k = 0; k < nk; k++) direction[b * nk + k] = x[k] - g * src[k];
        const double dl = reward[b] - K->penalty * (double)failed[b] - dt; /* eq. 6 */
        delta[b] = dl;
        const double step = isfinite(dl) ? dl : 0.0; /* a diverged row moves no weight */
        double c = K->critic_lr * step, v = 0.0;
        if (K->normalized) { /* eta / |phi - gamma phi'|^2: the step removes the fraction eta */
            c = dl * (K->critic_lr / fmax(square, 1e-12));
            c = isfinite(c) ? c : 0.0;
        }
        if (plain) { /* the paper's eq. 9 and 10, one actuator: both steps in one pass */
            const double a = K->actor_lr * step * noise[b];
            double pre = 0.0;
            for (int64_t k = 0; k < nk; k++) {
                wb[k] += c * (x[k] - g * src[k]); /* eq. 9 */
                wa[k] += x[k] * a;                /* eq. 10 */
                v += nphi[k] * wb[k];
                pre += nphi[k] * wa[k];
            }
            K->cache_value[b] = v;
            K->cache_pre[b] = pre;
        } else {
            if (K->critic_decay >= 0) {
                double *z = K->critic_trace + b * nk;
                for (int64_t k = 0; k < nk; k++) {
                    z[k] = z[k] * K->critic_decay + (x[k] - g * src[k]);
                    wb[k] += c * z[k]; /* eq. 9 along the trace */
                    v += nphi[k] * wb[k];
                }
                if (failed[b]) memset(z, 0, (size_t)nk * sizeof(double));
            } else {
                for (int64_t k = 0; k < nk; k++) {
                    wb[k] += c * (x[k] - g * src[k]); /* eq. 9 */
                    v += nphi[k] * wb[k];
                }
            }
            K->cache_value[b] = v;
            for (int64_t j = 0; j < nu; j++) {
                gain[j] = noise[b * nu + j];
                if (K->tanh_gradient) { /* du/dw_a = u_max (1 - tanh^2 A) phi, folded into n */
                    double pre = 0.0;
                    for (int64_t k = 0; k < nk; k++) pre += x[k] * wa[k * nu + j];
                    const double t = tanh(pre);
                    gain[j] *= K->u_max * (1.0 - t * t);
                }
            }
            const double a = K->actor_lr * step;
            for (int64_t j = 0; j < nu; j++) {
                double pre = 0.0;
                if (K->actor_decay >= 0) {
                    double *za = K->actor_trace + b * nk * nu;
                    for (int64_t k = 0; k < nk; k++) {
                        const int64_t i = k * nu + j;
                        za[i] = za[i] * K->actor_decay + x[k] * gain[j];
                        wa[i] += za[i] * a; /* eq. 10 along the trace */
                        pre += nphi[k] * wa[i];
                    }
                } else {
                    for (int64_t k = 0; k < nk; k++) {
                        wa[k * nu + j] += x[k] * (a * gain[j]); /* eq. 10 */
                        pre += nphi[k] * wa[k * nu + j];
                    }
                }
                K->cache_pre[b * nu + j] = pre;
            }
            if (failed[b] && K->actor_decay >= 0)
                memset(K->actor_trace + b * nk * nu, 0, (size_t)(nk * nu) * sizeof(double));
        }
        for (int64_t i = 0; i < d; i++) K->cache_obs[b * d + i] = next_obs[b * d + i];
    }
}

/* sizeof(kernel_t): the binding checks its mirror against it (a stale build is refused). */
int64_t rbf_kernel_size(void) { return (int64_t)sizeof(kernel_t); }


/* The Python module. The struct and rbf_features are reached through ctypes
 * (rbf_fused_kernels.py); the two passes of every control step are also module functions
 * (METH_FASTCALL), whose call costs a tenth of a ctypes call's ~2 us at B = 1. Their arguments
 * are those of rbf_act and rbf_update, each an address as a Python int (None: NULL) or an
 * int64 flag; the binding (rbf_fused.py) checks every buffer before it passes its address. */

static int pointer_args(PyObject *const *args, Py_ssize_t n, Py_ssize_t want, const char *name,
                        void **out) {
    if (n != want) {
        PyErr_Format(PyExc_TypeError, "%s takes %zd arguments (%zd given)", name, want, n);
        return -1;
    }
    for (Py_ssize_t i = 0; i < n; i++)
        out[i] = args[i] == Py_None ? NULL : PyLong_AsVoidPtr(args[i]);
    return PyErr_Occurred() ? -1 : 0;
}

/* act(K, obs, cached, phi, noise, value, sigma, u) */
static PyObject *py_act(PyObject *module, PyObject *const *args, Py_ssize_t n) {
    void *p[8];
    (void)module;
    if (pointer_args(args, n, 8, "act", p) < 0) return NULL;
    rbf_act(p[0], p[1], (int64_t)(intptr_t)p[2], p[3], p[4], p[5], p[6], p[7]);
    Py_RETURN_NONE;
}

/* update(K, phi, next_obs, reward, failed, noise, next_phi, store, direction, delta) */
static PyObject *py_update(PyObject *module, PyObject *const *args, Py_ssize_t n) {
    void *p[10];
    (void)module;
    if (pointer_args(args, n, 10, "update", p) < 0) return NULL;
    rbf_update(p[0], p[1], p[2], p[3], p[4], p[5], p[6], (int64_t)(intptr_t)p[7], p[8], p[9]);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"act", (PyCFunction)(void (*)(void))py_act, METH_FASTCALL, "rbf_act, by addresses."},
    {"update", (PyCFunction)(void (*)(void))py_update, METH_FASTCALL,
     "rbf_update, by addresses."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_rbf_fused",
    "learner.kernel=fused's compiled passes (rbf_fused_kernels.py, rbf_fused.py).", -1, methods,
};

PyMODINIT_FUNC PyInit__rbf_fused(void) { return PyModule_Create(&module); }
