/* Dijkstra from the split point over the CSR arrays an engine is handed (graph.indptr,
 * graph.head, graph.weight): the forward costs D[v] = min over predecessors p of
 * D[p] + w(p -> v), each one float64 addition, as the band rule reads them.
 *
 * forward_costs(indptr, head, weight, source, out) -> None
 *   indptr, head : buffers of int32 or int64 (C-contiguous), n_nodes + 1 and n_arcs entries
 *   weight       : buffer of float64, n_arcs entries
 *   source       : the split point's node
 *   out          : writable buffer of float64, n_nodes entries (filled with the costs)
 *
 * Only the Python C API and the buffer protocol: no numpy headers at build time. The
 * solve runs without the GIL. A lazy binary heap: a node may be pushed more than once,
 * at most once per arc into it, and is settled the first time it is popped.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

typedef struct {
    double key;
    int64_t node;
} Entry;

static int64_t at(const Py_buffer *b, Py_ssize_t i) {
    return b->itemsize == 4 ? (int64_t)((const int32_t *)b->buf)[i]
                            : ((const int64_t *)b->buf)[i];
}

static void push(Entry *heap, Py_ssize_t *size, double key, int64_t node) {
    Py_ssize_t i = (*size)++;
    while (i > 0) {
        Py_ssize_t parent = (i - 1) / 2;
        if (heap[parent].key <= key) break;
        heap[i] = heap[parent];
        i = parent;
    }
    heap[i].key = key;
    heap[i].node = node;
}

static Entry pop(Entry *heap, Py_ssize_t *size) {
    Entry top = heap[0];
    Entry last = heap[--(*size)];
    Py_ssize_t i = 0, n = *size;
    for (;;) {
        Py_ssize_t c = 2 * i + 1;
        if (c >= n) break;
        if (c + 1 < n && heap[c + 1].key < heap[c].key) c++;
        if (heap[c].key >= last.key) break;
        heap[i] = heap[c];
        i = c;
    }
    if (n > 0) heap[i] = last;
    return top;
}

static int index_buffer(Py_buffer *b, const char *what) {
    if (b->itemsize != 4 && b->itemsize != 8) {
        PyErr_Format(PyExc_TypeError, "%s must hold int32 or int64 indices, got %zd-byte items",
                     what, b->itemsize);
        return -1;
    }
    return 0;
}

static PyObject *forward_costs(PyObject *self, PyObject *args) {
    Py_buffer ptr, head, weight, out;
    long long source;
    if (!PyArg_ParseTuple(args, "y*y*y*Lw*", &ptr, &head, &weight, &source, &out))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t n_nodes = ptr.len / (ptr.itemsize ? ptr.itemsize : 1) - 1;
    Py_ssize_t n_arcs = head.len / (head.itemsize ? head.itemsize : 1);
    if (index_buffer(&ptr, "indptr") || index_buffer(&head, "head")) goto done;
    if (weight.itemsize != 8 || weight.len / 8 != n_arcs) {
        PyErr_SetString(PyExc_ValueError, "weight must be float64, one per arc");
        goto done;
    }
    if (out.itemsize != 8 || out.len / 8 != n_nodes) {
        PyErr_SetString(PyExc_ValueError, "out must be float64, one per node");
        goto done;
    }
    if (n_nodes < 1 || source < 0 || source >= n_nodes) {
        PyErr_Format(PyExc_ValueError, "source %lld is not a node of %zd", source, n_nodes);
        goto done;
    }
    double *D = (double *)out.buf;
    const double *w = (const double *)weight.buf;
    unsigned char *settled = calloc((size_t)n_nodes, 1);
    Entry *heap = malloc(sizeof(Entry) * (size_t)(n_arcs + 1));
    if (!settled || !heap) {
        free(settled);
        free(heap);
        PyErr_NoMemory();
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t v = 0; v < n_nodes; v++) D[v] = INFINITY;
    Py_ssize_t size = 0;
    D[source] = 0.0;
    push(heap, &size, 0.0, source);
    while (size > 0) {
        Entry e = pop(heap, &size);
        int64_t v = e.node;
        if (settled[v]) continue;
        settled[v] = 1;
        for (int64_t a = at(&ptr, v); a < at(&ptr, v + 1); a++) {
            int64_t x = at(&head, a);
            double nd = e.key + w[a];          /* one float64 addition */
            if (nd < D[x]) {
                D[x] = nd;
                push(heap, &size, nd, x);
            }
        }
    }
    Py_END_ALLOW_THREADS
    free(settled);
    free(heap);
    Py_INCREF(Py_None);
    result = Py_None;
done:
    PyBuffer_Release(&ptr);
    PyBuffer_Release(&head);
    PyBuffer_Release(&weight);
    PyBuffer_Release(&out);
    return result;
}

static PyMethodDef methods[] = {
    {"forward_costs", forward_costs, METH_VARARGS,
     "forward_costs(indptr, head, weight, source, out): Dijkstra's costs from source into out."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_csweep",
                                    "A compiled Dijkstra over CSR arrays.", -1, methods};

PyMODINIT_FUNC PyInit__csweep(void) { return PyModule_Create(&module); }
