# Declarations for the compiled build of labels.py (planners/native.py compiles the two
# together; the interpreted module defines a no-op of the same name).
#
# A label is a list that holds floats, a node, a flag and its parent label, created before
# it: labels never form reference cycles, so reference counting frees every one of them and
# the cyclic collector need never look at them. Untracked, they are out of its passes, which
# walked every label the lattice keeps (~10^5 a search).
cdef extern from "Python.h":
    void PyObject_GC_UnTrack(object op)


# labels.py's _label as a C function of the build (no Python call per label)
cdef list _label(double t, double e, double h, Py_ssize_t node, list parent,
                 double ft, double te)
