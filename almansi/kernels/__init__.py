"""Numba element loops.  Kernels take only arrays and numbers and write into a
preallocated CSR ``data`` array through a scatter map built once per mesh."""
