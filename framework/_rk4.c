/* Classical RK4 on xdot = (v, ABA(q, v, tau)) in one call: the stage arithmetic of
 * framework.dynamics.Dynamics._rk4 in C loops, around the four accelerations, which are the
 * caller's Python callable (Pinocchio's ABA). Each line is the numpy expression it replaces,
 * evaluated in the same order with the same roundings (IEEE add and multiply; built with
 * -ffp-contract=off, so no FMA), hence the same bits (tests/framework/test_rk4.py).
 * At B = 1 it replaces ~24 numpy operations (~9 us) by one call; at large B, passes over
 * memory that each operation made on its own. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#define BUFFER_CALLER "rk4"
#include "_float64_buffer.h"

/* rk4(acceleration, q, v, tau, h, q2, v2, q3, v3, q4, v4, q_next, v_next): the stages and
 * the result written into the last eight arrays (each like v; q and v: nq = nv). */
static PyObject *rk4(PyObject *module, PyObject *const *args, Py_ssize_t nargs) {
    (void)module;
    if (nargs != 13) {
        PyErr_Format(PyExc_TypeError, "rk4 takes 13 arguments (%zd given)", nargs);
        return NULL;
    }
    PyObject *accel = args[0];
    const double h = PyFloat_AsDouble(args[4]);
    if (h == -1.0 && PyErr_Occurred()) return NULL;
    Py_buffer in[3], st[8], acc[4];
    int n_in = 0, n_st = 0, n_acc = 0;
    PyObject *result = NULL;
    if (PyObject_GetBuffer(args[2], &in[1], PyBUF_STRIDES | PyBUF_FORMAT) < 0) return NULL;
    const Py_ssize_t n = in[1].len / 8; /* v's numbers (its bytes / 8): every array holds as many */
    PyBuffer_Release(&in[1]);
    static const char *names[] = {"q", "v", "tau"};
    for (; n_in < 3; n_in++)
        if (get_array(args[1 + n_in], &in[n_in], n, 0, names[n_in]) < 0) goto done;
    for (; n_st < 8; n_st++)
        if (get_array(args[5 + n_st], &st[n_st], n, 1, "an output") < 0) goto done;
    const double *q = in[0].buf, *v = in[1].buf;
    double *q2 = st[0].buf, *v2 = st[1].buf, *q3 = st[2].buf, *v3 = st[3].buf;
    double *q4 = st[4].buf, *v4 = st[5].buf, *qn = st[6].buf, *vn = st[7].buf;
    const double *a[4];
    const double hh = 0.5 * h, h6 = h / 6.0;
    PyObject *stage_q[4] = {args[1], args[5], args[7], args[9]};
    PyObject *stage_v[4] = {args[2], args[6], args[8], args[10]};
    for (int s = 0; s < 4; s++) {
        PyObject *call_args[3] = {stage_q[s], stage_v[s], args[3]};
        PyObject *out = PyObject_Vectorcall(accel, call_args, 3, NULL);
        if (out == NULL) goto done;
        int bad = get_array(out, &acc[n_acc], n, 0, "the acceleration");
        Py_DECREF(out); /* the buffer holds its own reference to the array */
        if (bad < 0) goto done;
        a[s] = acc[n_acc++].buf;
        const double *as = a[s];
        if (s == 0)
            for (Py_ssize_t i = 0; i < n; i++) {
                v2[i] = v[i] + hh * as[i]; /* v2 = v + 0.5 * h * a1 */
                q2[i] = q[i] + hh * v[i];  /* q + 0.5 * h * v */
            }
        else if (s == 1)
            for (Py_ssize_t i = 0; i < n; i++) {
                v3[i] = v[i] + hh * as[i]; /* v3 = v + 0.5 * h * a2 */
                q3[i] = q[i] + hh * v2[i]; /* q + 0.5 * h * v2 */
            }
        else if (s == 2)
            for (Py_ssize_t i = 0; i < n; i++) {
                v4[i] = v[i] + h * as[i]; /* v4 = v + h * a3 */
                q4[i] = q[i] + h * v3[i]; /* q + h * v3 */
            }
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        qn[i] = q[i] + h6 * ((v[i] + 2.0 * (v2[i] + v3[i])) + v4[i]);
        vn[i] = v[i] + h6 * ((a[0][i] + 2.0 * (a[1][i] + a[2][i])) + a[3][i]);
    }
    result = Py_None;
    Py_INCREF(result);
done:
    for (int i = 0; i < n_in; i++) PyBuffer_Release(&in[i]);
    for (int i = 0; i < n_st; i++) PyBuffer_Release(&st[i]);
    for (int i = 0; i < n_acc; i++) PyBuffer_Release(&acc[i]);
    return result;
}

static PyMethodDef methods[] = {
    {"rk4", (PyCFunction)(void (*)(void))rk4, METH_FASTCALL,
     "rk4(acceleration, q, v, tau, h, q2, v2, q3, v3, q4, v4, q_next, v_next)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_rk4",
    "RK4's stage arithmetic in one call, bit for bit numpy's (framework/dynamics.py).", -1, methods,
};

PyMODINIT_FUNC PyInit__rk4(void) { return PyModule_Create(&module); }
