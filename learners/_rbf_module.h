/* The Python module of either build (_rbf_fused.c, _rbf_exact.c: included at the end of each,
 * after its passes). The struct and rbf_features are reached through ctypes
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

#ifdef RBF_EXACT
static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_rbf_exact",
    "the torch kernel's passes in C, bit for bit (rbf_exact.py, rbf_fused.py).", -1, methods,
};

PyMODINIT_FUNC PyInit__rbf_exact(void) { return PyModule_Create(&module); }
#else
static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_rbf_fused",
    "learner.kernel=fused's compiled passes (rbf_fused_kernels.py, rbf_fused.py).", -1, methods,
};

PyMODINIT_FUNC PyInit__rbf_fused(void) { return PyModule_Create(&module); }
#endif
