/* Program and CSV text: rows of float64 columns formatted as Python's % does, in C.

   robotpolish writes tens of megabytes of fixed-point numbers per plan (joints.csv, trajectory.json,
   the robot programs). robotpolish.exporters._common.format_rows draws them with numpy; this is the
   same formatting as one loop over the values, an optional extension built at install: without a
   compiler the numpy path runs, with the same bytes.

   format_rows(parts, columns) -> str or None
       parts:   list of literal ASCII bytes, int d (a "%.<d>f" field) or None (a "%d" field), in
                row order; columns: a C-contiguous float64 buffer (n, fields).
       Each "%.<d>f" field is Python's: correctly rounded ("%.3f" % -0.0 is "-0.000"; nan, inf,
       -inf). Where |x| 10^d is an exact float integer away from a rounding tie (the float product
       is within its rounding error of a half otherwise) the digits come from integer arithmetic,
       else from the C library's printf, which rounds correctly too. "%d" truncates as int(x) does.
       None when the table holds what this does not format (a "%d" of a non-finite or huge value,
       a column count that does not match): the caller formats it by Python, which raises alike.
*/
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define FIELD_MAX 400 /* the longest "%.<d>f" of a double for d <= 60, and a "%d" */
#define DIGITS_MAX 60

static const double P10[] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                             1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
static const long long I10[] = {1LL,
                                10LL,
                                100LL,
                                1000LL,
                                10000LL,
                                100000LL,
                                1000000LL,
                                10000000LL,
                                100000000LL,
                                1000000000LL,
                                10000000000LL,
                                100000000000LL,
                                1000000000000LL,
                                10000000000000LL,
                                100000000000000LL,
                                1000000000000000LL,
                                10000000000000000LL,
                                100000000000000000LL};

/* the decimal digits of v >= 0, at out; returns how many */
static inline int put_uint(char *out, unsigned long long v) {
    char tmp[24];
    int n = 0;
    do {
        tmp[n++] = (char)('0' + v % 10);
        v /= 10;
    } while (v);
    for (int i = 0; i < n; i++) out[i] = tmp[n - 1 - i];
    return n;
}

/* "%.<d>f" % x at out (FIELD_MAX bytes); returns the length */
static inline int put_fixed(char *out, double x, int d) {
    if (!isfinite(x)) {
        if (isnan(x)) {
            memcpy(out, "nan", 3);
            return 3;
        }
        if (x > 0) {
            memcpy(out, "inf", 3);
            return 3;
        }
        memcpy(out, "-inf", 4);
        return 4;
    }
    if (d <= 17) {
        double y = fabs(x) * P10[d]; /* within half an ulp of the exact product */
        if (y < 4503599627370496.0 && fabs(y - floor(y) - 0.5) > 2.3e-16 * y) {
            long long a = llrint(y);
            long long ip = a / I10[d], fp = a - ip * I10[d];
            int n = 0;
            if (signbit(x)) out[n++] = '-';
            n += put_uint(out + n, (unsigned long long)ip);
            if (d) {
                out[n++] = '.';
                for (int i = d - 1; i >= 0; i--) {
                    out[n + i] = (char)('0' + fp % 10);
                    fp /= 10;
                }
                n += d;
            }
            return n;
        }
    }
    return snprintf(out, FIELD_MAX, "%.*f", d, x); /* near a tie, or large: printf is exact */
}

static PyObject *format_rows(PyObject *self, PyObject *args) {
    PyObject *parts, *columns;
    if (!PyArg_ParseTuple(args, "O!O", &PyList_Type, &parts, &columns)) return NULL;
    Py_ssize_t np_ = PyList_GET_SIZE(parts);
    /* parts as kinds: -2 literal, -1 "%d", d >= 0 "%.<d>f" */
    int *kind = PyMem_Malloc(sizeof(int) * (np_ ? np_ : 1));
    const char **lit = PyMem_Malloc(sizeof(char *) * (np_ ? np_ : 1));
    Py_ssize_t *litlen = PyMem_Malloc(sizeof(Py_ssize_t) * (np_ ? np_ : 1));
    if (!kind || !lit || !litlen) {
        PyMem_Free(kind);
        PyMem_Free(lit);
        PyMem_Free(litlen);
        return PyErr_NoMemory();
    }
    Py_ssize_t fields = 0, fixed_len = 0;
    for (Py_ssize_t i = 0; i < np_; i++) {
        PyObject *p = PyList_GET_ITEM(parts, i);
        if (p == Py_None) {
            kind[i] = -1;
            fields++;
        } else if (PyBytes_Check(p)) {
            kind[i] = -2;
            lit[i] = PyBytes_AS_STRING(p);
            litlen[i] = PyBytes_GET_SIZE(p);
            fixed_len += litlen[i];
        } else if (PyLong_Check(p)) {
            long d = PyLong_AsLong(p);
            if (d < 0 || d > DIGITS_MAX) {
                PyMem_Free(kind);
                PyMem_Free(lit);
                PyMem_Free(litlen);
                Py_RETURN_NONE;
            }
            kind[i] = (int)d;
            fields++;
        } else {
            PyMem_Free(kind);
            PyMem_Free(lit);
            PyMem_Free(litlen);
            PyErr_SetString(PyExc_TypeError, "parts: bytes, int or None");
            return NULL;
        }
    }
    Py_buffer view;
    if (PyObject_GetBuffer(columns, &view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) {
        PyMem_Free(kind);
        PyMem_Free(lit);
        PyMem_Free(litlen);
        return NULL;
    }
    PyObject *result = NULL;
    char *buf = NULL;
    if (view.ndim != 2 || view.itemsize != 8 || !view.format || strcmp(view.format, "d") != 0 ||
        view.shape[1] != fields) {
        result = Py_None;
        Py_INCREF(result);
        goto done;
    }
    Py_ssize_t n = view.shape[0];
    const double *x = (const double *)view.buf;
    Py_ssize_t row_max = fixed_len + fields * FIELD_MAX;
    Py_ssize_t cap = n * (fixed_len + fields * 16) + row_max + 1, used = 0;
    buf = malloc((size_t)cap);
    if (!buf) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t r = 0; r < n; r++) {
        if (used + row_max > cap) {
            Py_ssize_t grown = cap * 2 > used + row_max ? cap * 2 : used + row_max + 1;
            char *b = realloc(buf, (size_t)grown);
            if (!b) {
                PyErr_NoMemory();
                goto done;
            }
            buf = b;
            cap = grown;
        }
        const double *row = x + r * fields;
        Py_ssize_t j = 0;
        char *out = buf + used;
        for (Py_ssize_t i = 0; i < np_; i++) {
            int k = kind[i];
            if (k == -2) {
                memcpy(out, lit[i], (size_t)litlen[i]);
                out += litlen[i];
            } else if (k == -1) {
                double v = row[j++];
                if (!isfinite(v) || fabs(v) >= 9.2e18) {
                    result = Py_None;
                    Py_INCREF(result);
                    goto done;
                }
                long long t = (long long)v; /* int(v): towards zero, no sign on a zero */
                if (t < 0) {
                    *out++ = '-';
                    out += put_uint(out, (unsigned long long)(-t));
                } else {
                    out += put_uint(out, (unsigned long long)t);
                }
            } else {
                out += put_fixed(out, row[j++], k);
            }
        }
        used = out - buf;
    }
    result = PyUnicode_DecodeASCII(buf, used, "strict");
done:
    free(buf);
    PyBuffer_Release(&view);
    PyMem_Free(kind);
    PyMem_Free(lit);
    PyMem_Free(litlen);
    return result;
}

static PyMethodDef methods[] = {
    {"format_rows", format_rows, METH_VARARGS,
     "format_rows(parts, columns) -> str or None: rows of a float64 (n, fields) buffer as Python's %."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_ctext", "Rows of numbers as text, in C.", -1, methods};

PyMODINIT_FUNC PyInit__ctext(void) { return PyModule_Create(&module); }
