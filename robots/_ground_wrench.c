/* The ground's wrench on the leg chain's foot over a batch, in one call: Featherstone's RNEA
 * (Rigid Body Dynamics Algorithms, 2008, table 5.1) for a serial chain of revolute joints on a
 * foot at rest, its spatial vectors in the world frame about the world origin, its forward pass
 * only. The ground's wrench is the bodies' momentum rate less their weight, the foot's included:
 *     F = sum_k (I_k A_k + V_k x* I_k V_k) + I_foot A_0,    A_0 = -g
 * robots/ground_wrench.py holds the chain's numbers and compares this with Pinocchio's RNEA of
 * the chain on a free-flyer foot (the same wrench, up to rounding; tested).
 * Built with -ffp-contract=off (no FMA contraction): the same bits with or without the
 * instruction. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#define BUFFER_CALLER "wrench"
#include "../framework/_float64_buffer.h"

/* Four members at a time: GCC's vector extension makes each operation below one on four
 * lanes (AVX where the CPU has it, two SSE2 halves otherwise), element by element, so each
 * lane is the scalar arithmetic written here, the same bits on either. */
typedef double lane __attribute__((vector_size(4 * sizeof(double))));
#define LANES 4

static inline void cross(const lane *a, const lane *b, lane *out) {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

/* out = R x, R the rotation of a row-major 4 x 4 frame (12 numbers: its 3 top rows); or R^T x. */
static inline void rotate(const lane *frame, const lane *x, lane *out) {
    for (int i = 0; i < 3; i++)
        out[i] = frame[4 * i] * x[0] + frame[4 * i + 1] * x[1] + frame[4 * i + 2] * x[2];
}
static inline void rotate_back(const lane *frame, const lane *x, lane *out) {
    for (int i = 0; i < 3; i++)
        out[i] = frame[i] * x[0] + frame[4 + i] * x[1] + frame[8 + i] * x[2];
}

/* I_c w in the world: R (I (R^T w)), I the body's rotational inertia about its CoM, own frame. */
static inline void inertia_times(const lane *frame, const lane *inertia, const lane *w,
                                 lane *out) {
    lane local[3], y[3];
    rotate_back(frame, w, local);
    for (int i = 0; i < 3; i++)
        y[i] = inertia[3 * i] * local[0] + inertia[3 * i + 1] * local[1]
               + inertia[3 * i + 2] * local[2];
    rotate(frame, y, out);
}

#define WRENCH_BODY                                                                              \
    for (Py_ssize_t b0 = 0; b0 < rows; b0 += LANES) {                                            \
        const int used = rows - b0 < LANES ? (int)(rows - b0) : LANES;                           \
        lane frame[12], local[12], next[12];                                                     \
        lane w[3] = {0}, vo[3] = {0}; /* V = (w, v_O): the body's twist */                      \
        lane dw[3] = {0}, ao[3];      /* A = (dw, a_O), A_0 = -g */                             \
        for (int i = 0; i < 3; i++) ao[i] = (lane){0} - gravity[i];                              \
        lane f[3], nm[3]; /* the sum: the foot at rest, I_foot A_0 */                            \
        for (int i = 0; i < 3; i++) f[i] = foot[0] * ao[i];                                      \
        const lane foot_c[3] = {(lane){0} + foot[1], (lane){0} + foot[2], (lane){0} + foot[3]};  \
        cross(foot_c, f, nm);                                                                    \
        for (int k = 0; k < n; k++) {                                                            \
            lane s, c, qd_k, qdd_k; /* the lanes past the last member repeat it */               \
            for (int l = 0; l < LANES; l++) {                                                    \
                const Py_ssize_t row = (b0 + (l < used ? l : used - 1)) * n + k;                 \
                s[l] = sin(q[row]);                                                              \
                c[l] = 1.0 - cos(q[row]);                                                        \
                qd_k[l] = qd[row];                                                               \
                qdd_k[l] = qdd[row];                                                             \
            }                                                                                    \
            /* joint k's placement exp'd: E0 + sin q E1 + (1 - cos q) E2; the frame chained */   \
            const double *e0 = basis + 48 * k, *e1 = e0 + 16, *e2 = e0 + 32;                    \
            for (int j = 0; j < 12; j++) local[j] = e0[j] + s * e1[j] + c * e2[j];               \
            if (k == 0)                                                                          \
                memcpy(frame, local, sizeof frame);                                              \
            else {                                                                               \
                for (int i = 0; i < 3; i++)                                                      \
                    for (int j = 0; j < 4; j++) {                                                \
                        next[4 * i + j] = frame[4 * i] * local[j]                                \
                                          + frame[4 * i + 1] * local[4 + j]                      \
                                          + frame[4 * i + 2] * local[8 + j];                     \
                        if (j == 3) next[4 * i + j] += frame[4 * i + 3];                         \
                    }                                                                            \
                memcpy(frame, next, sizeof frame);                                               \
            }                                                                                    \
            const lane p[3] = {frame[3], frame[7], frame[11]};                                   \
            /* S = (s, p x s): the joint's motion subspace in the world, about the origin */      \
            lane axis[3], moment[3];                                                             \
            const lane axis_k[3] = {(lane){0} + axes[3 * k], (lane){0} + axes[3 * k + 1],        \
                                    (lane){0} + axes[3 * k + 2]};                                \
            rotate(frame, axis_k, axis);                                                         \
            cross(p, axis, moment);                                                              \
            for (int i = 0; i < 3; i++) { /* V_k = V_k-1 + S qd (table 5.1) */                    \
                w[i] += axis[i] * qd_k;                                                          \
                vo[i] += moment[i] * qd_k;                                                       \
            }                                                                                    \
            /* A_k = A_k-1 + S qdd + V_k x (S qd) (table 5.1) */                                 \
            lane t0[3], t1[3], t2[3];                                                            \
            cross(w, axis, t0);                                                                  \
            cross(w, moment, t1);                                                                \
            cross(vo, axis, t2);                                                                 \
            for (int i = 0; i < 3; i++) {                                                        \
                dw[i] += axis[i] * qdd_k + t0[i] * qd_k;                                         \
                ao[i] += moment[i] * qdd_k + (t1[i] + t2[i]) * qd_k;                             \
            }                                                                                    \
            /* the body: mass m, CoM c = R lever + p, inertia I about c (own frame) */           \
            double own[13][LANES]; /* (m, lever, inertia): each lane its member's */           \
            for (int l = 0; l < LANES; l++) {                                                    \
                const Py_ssize_t row = b0 + (l < used ? l : used - 1);                           \
                const double *body = bodies + body_stride * row + 13 * k;                        \
                for (int i = 0; i < 13; i++) own[i][l] = body[i];                                \
            }                                                                                    \
            lane m, lever[3], inertia[9];                                                        \
            memcpy(&m, own[0], sizeof m);                                                        \
            memcpy(lever, own[1], sizeof lever);                                                 \
            memcpy(inertia, own[4], sizeof inertia);                                             \
            lane com[3], lin[3], lin_a[3], tmp[3], iw[3], idw[3], h[3], ang[3];                  \
            rotate(frame, lever, com);                                                           \
            for (int i = 0; i < 3; i++) com[i] += p[i];                                          \
            cross(w, com, tmp); /* L = m (v_O + w x c): the linear momentum */                   \
            for (int i = 0; i < 3; i++) lin[i] = m * (vo[i] + tmp[i]);                           \
            cross(dw, com, tmp); /* (I A)_lin = m (a_O + dw x c) */                              \
            for (int i = 0; i < 3; i++) lin_a[i] = m * (ao[i] + tmp[i]);                         \
            inertia_times(frame, inertia, w, iw);                                                \
            inertia_times(frame, inertia, dw, idw);                                              \
            cross(com, lin, tmp); /* H = I_c w + c x L: the angular momentum about O */          \
            for (int i = 0; i < 3; i++) h[i] = iw[i] + tmp[i];                                   \
            cross(com, lin_a, tmp); /* (I A)_ang = I_c dw + c x (I A)_lin */                     \
            for (int i = 0; i < 3; i++) ang[i] = idw[i] + tmp[i];                                \
            /* F_k = I A + V x* I V (table 5.1): (IA)_lin + w x L, (IA)_ang + w x H + v_O x L */   \
            lane wl[3], wh[3], vl[3];                                                            \
            cross(w, lin, wl);                                                                   \
            cross(w, h, wh);                                                                     \
            cross(vo, lin, vl);                                                                  \
            for (int i = 0; i < 3; i++) {                                                        \
                f[i] += lin_a[i] + wl[i];                                                        \
                nm[i] += ang[i] + wh[i] + vl[i];                                                 \
            }                                                                                    \
        }                                                                                        \
        for (int l = 0; l < used; l++) { /* Pinocchio's order: force, then moment */             \
            double *o = out + 6 * (b0 + l);                                                      \
            for (int i = 0; i < 3; i++) {                                                        \
                o[i] = f[i][l];                                                                  \
                o[3 + i] = nm[i][l];                                                             \
            }                                                                                    \
        }                                                                                        \
    }

#define WRENCH_ARGS                                                                              \
    Py_ssize_t rows, int n, const double *q, const double *qd, const double *qdd,               \
        const double *basis, const double *axes, const double *bodies, Py_ssize_t body_stride,  \
        const double *foot, const double *gravity, double *out

/* AVX's four lanes where the CPU has it; each lane's operations are the same either way. */
__attribute__((target("avx"))) static void wrench_avx(WRENCH_ARGS) { WRENCH_BODY }
static void wrench_sse2(WRENCH_ARGS) { WRENCH_BODY }

/* wrench(q, qd, qdd, basis, axes, bodies, foot, gravity, out): q, qd, qdd [B, n]; basis
 * [n, 3, 16] = joint k's (E0, E1, E2) as robots/leg_kinematics.py; axes [n, 3] = the joints'
 * unit axes, own frames; bodies [n, 13] = (m, CoM [3], rotational inertia about the CoM [3, 3]),
 * each in its joint's frame, shared by every row, or [B, n, 13], each row's own (robots on
 * their own plants); foot [4] = (m, CoM [3]) in the world; gravity [3]; writes out
 * [B, 6] = (f, n), the ground's wrench on the foot, world frame, n about the origin. */
static PyObject *wrench(PyObject *module, PyObject *const *args, Py_ssize_t nargs) {
    (void)module;
    if (nargs != 9) {
        PyErr_Format(PyExc_TypeError, "wrench takes 9 arguments (%zd given)", nargs);
        return NULL;
    }
    const Py_ssize_t n = float64_groups(args[4], 3); /* axes: 3 numbers a joint */
    if (n < 0) return NULL;
    if (n < 1 || n > 64) {
        PyErr_Format(PyExc_ValueError, "wrench: axes must hold 1 to 64 joints (%zd)", n);
        return NULL;
    }
    const Py_ssize_t rows = float64_groups(args[0], n); /* q: n numbers a member */
    const Py_ssize_t body_groups = float64_groups(args[5], 13);
    if (rows < 0 || body_groups < 0) return NULL;
    const int per_row = body_groups != n; /* else bodies [B, n, 13]: get_array checks */
    Py_buffer v[9];
    int got = 0;
    PyObject *result = NULL;
    const Py_ssize_t size[9] = {rows * n, rows * n, rows * n, n * 48, n * 3,
                                (per_row ? rows : 1) * n * 13, 4, 3, rows * 6};
    const Py_ssize_t stride = per_row ? n * 13 : 0;
    static const char *names[9] = {"q", "qd", "qdd", "basis", "axes", "bodies", "foot",
                                   "gravity", "out"};
    for (; got < 9; got++)
        if (get_array(args[got], &v[got], size[got], got == 8, names[got]) < 0) goto done;
    if (__builtin_cpu_supports("avx"))
        wrench_avx(rows, (int)n, v[0].buf, v[1].buf, v[2].buf, v[3].buf, v[4].buf, v[5].buf,
                   stride, v[6].buf, v[7].buf, v[8].buf);
    else
        wrench_sse2(rows, (int)n, v[0].buf, v[1].buf, v[2].buf, v[3].buf, v[4].buf, v[5].buf,
                    stride, v[6].buf, v[7].buf, v[8].buf);
    result = Py_None;
    Py_INCREF(result);
done:
    for (int i = 0; i < got; i++) PyBuffer_Release(&v[i]);
    return result;
}

static PyMethodDef methods[] = {
    {"wrench", (PyCFunction)(void (*)(void))wrench, METH_FASTCALL,
     "wrench(q, qd, qdd, basis, axes, bodies, foot, gravity, out)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_ground_wrench",
    "The ground's wrench on the leg chain's foot in one call (robots/ground_wrench.py).", -1,
    methods,
};

PyMODINIT_FUNC PyInit__ground_wrench(void) { return PyModule_Create(&module); }
