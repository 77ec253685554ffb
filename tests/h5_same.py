# h5_same.py A B: every dataset and attribute of HDF5 file A equals B's bit for bit (NaN equals
# NaN), wall times and the provenance of the invocation excepted; prints the datasets compared.
# Used by tests/test_mpi_sweep.sh and bench/mpi_paper.sh.
import sys, h5py, numpy as np
a, b = h5py.File(sys.argv[1], 'r'), h5py.File(sys.argv[2], 'r')
def wall(name):
    # wall times, and the provenance of the invocation that wrote the file (its time,
    # host and command line: the resumed file keeps the first invocation's)
    return name.startswith('wall_') or name in ('sweep_summary', 'created', 'host',
                                                 'command_line', 'git_commit')
def same(x, y):
    x, y = np.asarray(x), np.asarray(y)
    return x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes()
names = []
a.visit(names.append)
other = []
b.visit(other.append)
assert sorted(names) == sorted(other), 'objects differ: %s' % sorted(set(names) ^ set(other))
n = 0
for name in names + ['/']:
    oa, ob = a[name], b[name]
    if isinstance(oa, h5py.Dataset) and name != 'summary/wall_time':
        assert same(oa[()], ob[()]), 'dataset %s differs' % name
        n += 1
    assert sorted(oa.attrs) == sorted(ob.attrs), '%s: attributes differ' % name
    for k in oa.attrs:
        if not wall(k):
            assert same(oa.attrs[k], ob.attrs[k]), '%s: attribute %s differs' % (name, k)
# sweep_summary without its last entry (wall_total)
for c in a:
    if 'sweep_summary' in a[c].attrs:
        assert same(a[c].attrs['sweep_summary'][:-1], b[c].attrs['sweep_summary'][:-1]), c
assert n > 0, 'no dataset compared'
print(n, 'datasets equal')
