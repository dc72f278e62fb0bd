/* The Coulomb contact problem of a whole batch in one call: ADMM on each robot's Delassus
 * system, robot after robot, without a Python call per robot (framework/contact_batch.py).
 *
 * Per robot, with m = 3n (n point contacts, each block (t_x, t_y, n): the normal last):
 *
 *     find λ ∈ K = Π K_μ,  σ = Gλ + g,  σ + s(σ) ∈ K*,  λ ⊥ σ + s(σ),   s(σ)_k = μ‖σ_t,k‖ e_n
 *
 * (the De Saxcé form of the Coulomb NCP, as Pinocchio's ADMMConstraintSolver solves it). ADMM
 * with penalty ρ on the split λ = z, z ∈ K, dual y (scaled form, y = ρu):
 *
 *     (G + ρI) x = ρz − y − g − s              (x-update: G + ρI is positive definite, G ≥ 0)
 *     z⁺ = P_K(x + y/ρ)                        (the cones' projection, per contact)
 *     y⁺ = y + ρ(x − z⁺)                       (= ρ·P_K°(x + y/ρ): −y⁺ ∈ K*, ⊥ z⁺, Moreau)
 *
 * z⁺ is feasible and complementary to −y⁺ by construction, so the two residuals are the primal
 * r_p = ‖x − z⁺‖∞ (N·s) and the dual r_d = ‖Gz⁺ + g + s + y⁺‖∞ (m/s): −y⁺ against the true
 * σ + s. It stops when both are ≤ tol. ρ starts at ρ0 = tr(G)/m (or the caller's) and is
 * rescaled by √(ρ0 r_p / r_d) when that is beyond 10 or 1/10 (by at most 5× a step, within
 * 1e±6 of ρ0). (OSQP's rule, which scales each residual by its iterates' size, stalls on
 * tipping feet: 5 of 233 problems after 2,000 iterations, against none past 500 with this.)
 * The De Saxcé term of the x-update is taken from the dual, s = μ‖y_t‖ e_n. Where every
 * contact separates (g_n ≥ 0), λ = 0 with no iteration.
 * The result is λ = z⁺ (in K exactly). Warm start: the caller's λ, y and ρ.
 * Built with -O3 only (no fast-math): IEEE results, deterministic per robot, independent of B. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define BUFFER_CALLER "admm"
#include "_float64_buffer.h"

/* λ_k ← P_{K_μ}(λ_k) for the 3-block (t_x, t_y, n). */
static void project_cone(double *l, double mu) {
    const double tn = sqrt(l[0] * l[0] + l[1] * l[1]), n = l[2];
    if (tn <= mu * n) return;           /* inside the cone */
    if (mu * tn <= -n) {                /* inside the polar cone: the apex */
        l[0] = l[1] = l[2] = 0.0;
        return;
    }
    const double n2 = (mu * tn + n) / (mu * mu + 1.0); /* onto the cone's surface */
    const double scale = mu * n2 / tn;
    l[0] *= scale;
    l[1] *= scale;
    l[2] = n2;
}

/* L Lᵀ = S (S k × k symmetric positive definite): L's strict lower triangle, 1 / L_ii on the
 * diagonal; -1 if S is not positive definite. */
static int cholesky(const double *S, int k, double *L) {
    for (int i = 0; i < k; i++)
        for (int j = 0; j <= i; j++) {
            double sum = S[i * k + j];
            for (int l = 0; l < j; l++) sum -= L[i * k + l] * L[j * k + l];
            if (i == j) {
                if (!(sum > 0.0)) return -1;
                L[i * k + i] = 1.0 / sqrt(sum);
            } else {
                L[i * k + j] = sum * L[j * k + j];
            }
        }
    return 0;
}

/* x ← (L Lᵀ)⁻¹ x. */
static void cholesky_solve(const double *L, int k, double *x) {
    for (int i = 0; i < k; i++) {
        double sum = x[i];
        for (int l = 0; l < i; l++) sum -= L[i * k + l] * x[l];
        x[i] = sum * L[i * k + i];
    }
    for (int i = k - 1; i >= 0; i--) {
        double sum = x[i];
        for (int l = i + 1; l < k; l++) sum -= L[l * k + i] * x[l];
        x[i] = sum * L[i * k + i];
    }
}

/* One robot's problem, G = A W Aᵀ (A m × nb, W nb × nb positive definite: the base's block of
 * M⁻¹), and the factor of K(ρ) = ρW⁻¹ + AᵀA, for (G + ρI)⁻¹ = ρ⁻¹(I − A K⁻¹ Aᵀ) (Woodbury). */
typedef struct {
    int m, nb;
    const double *A, *W;
    double *Winv, *AtA, *K, *t; /* nb × nb, nb × nb, nb × nb, nb */
} Delassus;

static int factor(Delassus *d, double rho) {
    const int k = d->nb;
    for (int i = 0; i < k * k; i++) d->K[i] = rho * d->Winv[i] + d->AtA[i];
    return cholesky(d->K, k, d->K);
}

/* x ← (G + ρI)⁻¹ x. */
static void solve_damped(Delassus *d, double rho, double *x) {
    const int m = d->m, k = d->nb;
    for (int j = 0; j < k; j++) d->t[j] = 0.0;
    for (int i = 0; i < m; i++)
        for (int j = 0; j < k; j++) d->t[j] += d->A[i * k + j] * x[i]; /* Aᵀx */
    cholesky_solve(d->K, k, d->t);
    for (int i = 0; i < m; i++) {
        double sum = x[i];
        for (int j = 0; j < k; j++) sum -= d->A[i * k + j] * d->t[j];
        x[i] = sum / rho;
    }
}

/* σ = Gz + g = A W Aᵀ z + g, and s = μ‖σ_t‖ per contact into s[k]. */
static void velocities(Delassus *d, const double *g, const double *z, const double *mu, int n,
                       double *sigma, double *s) {
    const int m = d->m, k = d->nb;
    double u[6] = {0}, wu[6] = {0};
    for (int i = 0; i < m; i++)
        for (int j = 0; j < k; j++) u[j] += d->A[i * k + j] * z[i];
    for (int i = 0; i < k; i++)
        for (int j = 0; j < k; j++) wu[i] += d->W[i * k + j] * u[j];
    for (int i = 0; i < m; i++) {
        double sum = g[i];
        for (int j = 0; j < k; j++) sum += d->A[i * k + j] * wu[j];
        sigma[i] = sum;
    }
    for (int c = 0; c < n; c++)
        s[c] = mu[c] * sqrt(sigma[3 * c] * sigma[3 * c] + sigma[3 * c + 1] * sigma[3 * c + 1]);
}

/* One robot's solve; returns its iterations (> max_iter: W or K not positive definite). */
static int solve_one(Delassus *d, const double *g, const double *mu, int n, double tol,
                     int max_iter, double *lam, double *y, double *rho_io, double *residual,
                     double *work) {
    const int m = 3 * n, k = d->nb;
    double *x = work, *sigma = x + m, *s = sigma + m, *w = s + n;
    int apart = 1; /* every contact separating without force: λ = 0 solves it exactly */
    for (int c = 0; c < n; c++) apart &= g[3 * c + 2] >= 0.0;
    if (apart) {
        for (int i = 0; i < m; i++) lam[i] = y[i] = 0.0;
        *residual = 0.0;
        return 0;
    }
    /* W⁻¹ from W's factor, AᵀA, and tr(G) = tr(W AᵀA) */
    if (cholesky(d->W, k, d->K) < 0) return max_iter + 1;
    for (int j = 0; j < k; j++) {
        for (int i = 0; i < k; i++) d->t[i] = i == j;
        cholesky_solve(d->K, k, d->t);
        for (int i = 0; i < k; i++) d->Winv[i * k + j] = d->t[i];
    }
    for (int i = 0; i < k; i++)
        for (int j = 0; j < k; j++) {
            double sum = 0.0;
            for (int r = 0; r < m; r++) sum += d->A[r * k + i] * d->A[r * k + j];
            d->AtA[i * k + j] = sum;
        }
    double trace = 0.0;
    for (int i = 0; i < k; i++)
        for (int j = 0; j < k; j++) trace += d->W[i * k + j] * d->AtA[j * k + i];
    const double rho0 = trace > 0.0 ? trace / m : 1.0, rho_min = 1e-6 * rho0, rho_max = 1e6 * rho0;
    double rho = *rho_io > 0.0 ? *rho_io : rho0;
    for (int c = 0; c < n; c++) project_cone(lam + 3 * c, mu[c]);
    if (factor(d, rho) < 0) return max_iter + 1;
    double r_p = INFINITY, r_d = INFINITY;
    int it = 0;
    while (it < max_iter) {
        it++;
        /* s from the dual's tangent part (−y ≈ σ + s): the fixed point's, as Pinocchio's ADMM */
        for (int i = 0; i < m; i++) x[i] = rho * lam[i] - y[i] - g[i];
        for (int c = 0; c < n; c++)
            x[3 * c + 2] -= mu[c] * sqrt(y[3 * c] * y[3 * c] + y[3 * c + 1] * y[3 * c + 1]);
        solve_damped(d, rho, x);
        r_p = 0.0;
        for (int i = 0; i < m; i++) w[i] = x[i] + y[i] / rho;
        for (int c = 0; c < n; c++) project_cone(w + 3 * c, mu[c]);
        for (int i = 0; i < m; i++) {
            y[i] += rho * (x[i] - w[i]);
            r_p = fmax(r_p, fabs(x[i] - w[i]));
            lam[i] = w[i];
        }
        velocities(d, g, lam, mu, n, sigma, s);
        r_d = 0.0;
        for (int i = 0; i < m; i++) {
            const double e = sigma[i] + y[i] + ((i % 3 == 2) ? s[i / 3] : 0.0);
            r_d = fmax(r_d, fabs(e));
        }
        if (r_p <= tol && r_d <= tol) break;
        /* balance the residuals: ρ0·r_p against r_d, both in m/s (at most 5× a step) */
        const double ratio = sqrt(rho0 * r_p / fmax(r_d, 1e-300));
        if (ratio > 10.0 || ratio < 0.1) {
            rho = fmin(fmax(rho * fmin(fmax(ratio, 0.2), 5.0), rho_min), rho_max);
            if (factor(d, rho) < 0) return max_iter + 1;
        }
    }
    *rho_io = rho;
    *residual = fmax(r_p, r_d);
    return it;
}

/* admm(A, W, g, mu, lam, y, rho, iterations, residual, tol, max_iter): for each robot b of B,
 * G = A W Aᵀ with A [B, m, nb], W [B, nb, nb] (nb ≤ 6), g [B, m], mu [n] (per contact), lam,
 * y [B, m] (warm start in, result out), rho [B] (≤ 0: the default), iterations and residual
 * [B] out (float64). */
static PyObject *admm(PyObject *module, PyObject *const *args, Py_ssize_t nargs) {
    (void)module;
    if (nargs != 11) {
        PyErr_Format(PyExc_TypeError, "admm takes 11 arguments (%zd given)", nargs);
        return NULL;
    }
    const double tol = PyFloat_AsDouble(args[9]);
    if (tol == -1.0 && PyErr_Occurred()) return NULL;
    const long max_iter = PyLong_AsLong(args[10]);
    if (max_iter == -1 && PyErr_Occurred()) return NULL;
    const Py_ssize_t n = float64_groups(args[3], 1), B = float64_groups(args[6], 1);
    if (n < 0 || B < 0) return NULL;
    const Py_ssize_t m = 3 * n, nbb = B > 0 ? float64_groups(args[1], B) : 0;
    Py_ssize_t nb = 0;
    while (nb < 6 && (nb + 1) * (nb + 1) <= nbb) nb++;
    if (nb < 1 || nb * nb != nbb) {
        PyErr_SetString(PyExc_ValueError, "admm: W must be [B, nb, nb] with 1 <= nb <= 6");
        return NULL;
    }
    Py_buffer buf[9];
    int held = 0;
    PyObject *result = NULL;
    double *work = NULL;
    const Py_ssize_t sizes[9] = {B * m * nb, B * nb * nb, B * m, n, B * m, B * m, B, B, B};
    static const char *names[] = {"A", "W", "g", "mu", "lam", "y", "rho", "iterations",
                                  "residual"};
    for (; held < 9; held++)
        if (get_array(args[held], &buf[held], sizes[held], held >= 4, names[held]) < 0) goto done;
    work = malloc(sizeof(double) * (4 * m + n + 3 * nb * nb + nb));
    if (work == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    const double *A = buf[0].buf, *W = buf[1].buf, *g = buf[2].buf, *mu = buf[3].buf;
    double *lam = buf[4].buf, *y = buf[5].buf, *rho = buf[6].buf, *iters = buf[7].buf;
    double *residual = buf[8].buf, *scratch = work + 4 * m + n;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t b = 0; b < B; b++) {
        Delassus d = {(int)m, (int)nb, A + b * m * nb, W + b * nb * nb,
                      scratch, scratch + nb * nb, scratch + 2 * nb * nb, scratch + 3 * nb * nb};
        residual[b] = INFINITY;
        iters[b] = solve_one(&d, g + b * m, mu, (int)n, tol, (int)max_iter, lam + b * m,
                             y + b * m, rho + b, residual + b, work);
    }
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    free(work);
    for (int i = 0; i < held; i++) PyBuffer_Release(&buf[i]);
    return result;
}

static PyMethodDef methods[] = {
    {"admm", (PyCFunction)(void (*)(void))admm, METH_FASTCALL,
     "admm(A, W, g, mu, lam, y, rho, iterations, residual, tol, max_iter)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_contact_admm",
    "The batch's Coulomb contact problems solved by ADMM in one call (framework/contact_batch.py).",
    -1, methods,
};

PyMODINIT_FUNC PyInit__contact_admm(void) { return PyModule_Create(&module); }
