/* One C-contiguous float64 buffer argument, checked, for the package's C calls
 * (framework/_rk4.c, robots/_leg_kinematics.c, robots/_ground_wrench.c). Define BUFFER_CALLER
 * (the call's name, for the error message) before including. */
#ifndef PINRL_FLOAT64_BUFFER_H
#define PINRL_FLOAT64_BUFFER_H
#include <Python.h>

/* A C-contiguous float64 buffer of exactly n numbers; -1 with TypeError otherwise. */
static int get_array(PyObject *obj, Py_buffer *view, Py_ssize_t n, int writable, const char *what) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    int ok = PyObject_GetBuffer(obj, view, flags) == 0;
    if (ok && (view->itemsize != 8 || view->format == NULL || view->format[0] != 'd'
               || view->format[1] != '\0' || view->len != n * 8)) {
        PyBuffer_Release(view);
        ok = 0;
    }
    if (ok) return 0;
    PyErr_Clear(); /* the buffer's own reason (not contiguous, read-only, ...) is in ours */
    PyErr_Format(PyExc_TypeError,
                 BUFFER_CALLER ": %s must be a C-contiguous%s float64 array of %zd numbers", what,
                 writable ? ", writable" : "", n);
    return -1;
}
/* How many groups of `per` 8-byte numbers obj's buffer holds (its bytes / (8 per), rounded
 * down: get_array then checks the exact size); -1 with the buffer's error. */
static inline Py_ssize_t float64_groups(PyObject *obj, Py_ssize_t per) {
    Py_buffer probe;
    if (PyObject_GetBuffer(obj, &probe, PyBUF_SIMPLE) < 0) return -1;
    const Py_ssize_t groups = probe.len / (8 * per);
    PyBuffer_Release(&probe);
    return groups;
}
#endif
