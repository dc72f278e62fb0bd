/* The leg chain's batched forward kinematics in one call: the whole robot's CoM and the top
 * body's placement (and, given a reference rotation R, the cosine of the top rotation's angle
 * from it), the equations of robots/leg_kinematics.py's numpy lines (the reference) without
 * their temporaries, row by row:
 * - joint k's local placement E0 + sin q_k E1 + (1 - cos q_k) E2 (Rodrigues);
 * - frames[k] = frames[k - 1] @ local[k];
 * - the CoM: (the foot's m c + sum_k frames[k] @ m_k (c_k, 1)) / M;
 * - cos tilt = clip((trace(R^T top) - 1) / 2, -1, 1).
 * Its sums run in its own order: equal to the numpy lines to rounding (1e-14,
 * tests/robots/test_leg_kinematics.py), and each row's numbers independent of the batch. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#define BUFFER_CALLER "chain"
#include "../framework/_float64_buffer.h"

#define CHAIN_BODY                                                                               \
    for (Py_ssize_t b = 0; b < rows; b++) {                                                      \
        const double *t = x + b * n;                                                             \
        double frame[16], local[16], next[16];                                                   \
        double w0 = base[0], w1 = base[1], w2 = base[2];                                        \
        for (int k = 0; k < n; k++) {                                                            \
            const double s = sin(t[k]), c = 1.0 - cos(t[k]);                                     \
            const double *e0 = basis + 48 * k, *e1 = e0 + 16, *e2 = e0 + 32;                    \
            for (int j = 0; j < 16; j++) local[j] = e0[j] + s * e1[j] + c * e2[j];               \
            if (k == 0)                                                                          \
                memcpy(frame, local, sizeof frame);                                              \
            else {                                                                               \
                for (int i = 0; i < 4; i++)                                                      \
                    for (int j = 0; j < 4; j++) {                                                \
                        double acc = 0.0;                                                        \
                        for (int l = 0; l < 4; l++) acc += frame[4 * i + l] * local[4 * l + j];  \
                        next[4 * i + j] = acc;                                                   \
                    }                                                                            \
                memcpy(frame, next, sizeof frame);                                               \
            }                                                                                    \
            const double *m = levers + lever_stride * b + 4 * k;                                 \
            double y[3];                                                                         \
            for (int i = 0; i < 3; i++) {                                                        \
                const double *r = frame + 4 * i;                                                 \
                y[i] = r[0] * m[0] + r[1] * m[1] + r[2] * m[2] + r[3] * m[3];                    \
            }                                                                                    \
            w0 = w0 + y[0];                                                                      \
            w1 = w1 + y[1];                                                                      \
            w2 = w2 + y[2];                                                                      \
        }                                                                                        \
        const double mass = masses[mass_stride * b];                                             \
        com[3 * b] = w0 / mass;                                                                  \
        com[3 * b + 1] = w1 / mass;                                                              \
        com[3 * b + 2] = w2 / mass;                                                              \
        memcpy(top + 16 * b, frame, sizeof frame);                                               \
        if (reference != NULL) {                                                                 \
            double trace = 0.0;                                                                  \
            for (int i = 0; i < 3; i++) {                                                        \
                const double *r = reference + 3 * i, *f = frame + 4 * i;                         \
                trace += r[0] * f[0] + r[1] * f[1] + r[2] * f[2];                                \
            }                                                                                    \
            const double c = (trace - 1.0) / 2.0; /* np.clip's NaN stays NaN */                  \
            cos_tilt[b] = c < -1.0 ? -1.0 : (c > 1.0 ? 1.0 : c);                                 \
        }                                                                                        \
    }

#define CHAIN_ARGS                                                                               \
    Py_ssize_t rows, int n, const double *x, const double *basis, const double *levers,        \
        Py_ssize_t lever_stride, const double *base, const double *masses,                     \
        Py_ssize_t mass_stride, double *com, double *top, const double *reference,             \
        double *cos_tilt

static void chain_rows(CHAIN_ARGS) { CHAIN_BODY }

/* chain(x, basis, levers, base, mass, com, top, reference, cos_tilt): x = q [B, n]; basis
 * [n, 3, 16] = joint k's (E0, E1, E2) (placement . exp(q [a]x) = E0 + sin q E1 + (1 - cos q)
 * E2, row-major 4 x 4); levers [n, 4] = m_k (c_k, 1) and mass [1] = M, shared by every row, or
 * levers [B, n, 4] and mass [B], each row's own (robots on their own plants); base [3] = the
 * foot's m c; writes com [B, 3] and top [B, 16] (the last joint's world placement); reference
 * [9] (a row-major rotation) and cos_tilt [B] both None, or the cosine of the top rotation's
 * angle from the reference. */
static PyObject *chain(PyObject *module, PyObject *const *args, Py_ssize_t nargs) {
    (void)module;
    if (nargs != 9) {
        PyErr_Format(PyExc_TypeError, "chain takes 9 arguments (%zd given)", nargs);
        return NULL;
    }
    const Py_ssize_t n = float64_groups(args[1], 48);    /* basis: 48 numbers a joint */
    const Py_ssize_t rows = float64_groups(args[6], 16); /* top: 16 numbers a member */
    const Py_ssize_t lever_groups = float64_groups(args[2], 4);
    if (n < 0 || rows < 0 || lever_groups < 0) return NULL;
    if (n < 1 || n > 64) {
        PyErr_Format(PyExc_ValueError, "chain: basis must hold 1 to 64 joints (%zd)", n);
        return NULL;
    }
    const int per_row = lever_groups != n; /* else levers [B, n, 4]: get_array checks */
    const int tilt = args[7] != Py_None || args[8] != Py_None; /* both or neither */
    Py_buffer v[9];
    int got = 0;
    PyObject *result = NULL;
    const Py_ssize_t size[9] = {rows * n, n * 48, (per_row ? rows : 1) * n * 4, 3,
                                per_row ? rows : 1, rows * 3, rows * 16, 9, rows};
    static const char *names[9] = {"x", "basis", "levers", "base", "mass", "com", "top",
                                   "reference", "cos_tilt"};
    for (; got < (tilt ? 9 : 7); got++)
        if (get_array(args[got], &v[got], size[got], got == 5 || got == 6 || got == 8,
                      names[got]) < 0)
            goto done;
    const double *reference = tilt ? v[7].buf : NULL;
    double *cos_tilt = tilt ? v[8].buf : NULL;
    chain_rows(rows, (int)n, v[0].buf, v[1].buf, v[2].buf, per_row ? n * 4 : 0, v[3].buf,
               v[4].buf, per_row ? 1 : 0, v[5].buf, v[6].buf, reference, cos_tilt);
    result = Py_None;
    Py_INCREF(result);
done:
    for (int i = 0; i < got; i++) PyBuffer_Release(&v[i]);
    return result;
}

static PyMethodDef methods[] = {
    {"chain", (PyCFunction)(void (*)(void))chain, METH_FASTCALL,
     "chain(x, basis, levers, base, mass, com, top, reference, cos_tilt)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_leg_kinematics",
    "The leg chain's CoM and top placement in one call (robots/leg_kinematics.py).", -1, methods,
};

PyMODINIT_FUNC PyInit__leg_kinematics(void) { return PyModule_Create(&module); }
