# One test program per module; each links the library and may reach internal functions.
test_programs = {
  'mesh' : 'test_mesh.c',
  'flow' : 'test_flow.c',
  'flow_adjoint' : 'test_flow_adjoint.c',
  'spice' : 'test_spice.c',
  'design' : 'test_design.c',
  'run' : 'test_run.c',
  'sweep' : 'test_sweep.c',
  'threads' : 'test_threads.c',
  'inverse' : 'test_inverse.c',
  'scene' : 'test_scene.c',
  'energy' : 'test_energy.c',
  'shape' : 'test_shape.c',
  'curvature' : 'test_curvature.c',
  'adjoint' : 'test_adjoint.c',
  'field' : 'test_field.c',
  'extremes' : 'test_extremes.c',
  'inverse_forward' : 'test_inverse_forward.c',
  'inverse_gradient' : 'test_inverse_gradient.c',
  'xdmf' : 'test_xdmf.c',
  'selfcheck' : 'test_selfcheck.c',
  'contact' : 'test_contact.c',
  'metric' : 'test_metric.c',
}

foreach name, src : test_programs
  exe = executable('test_' + name, src,
    include_directories : [inc, build_inc],
    link_with : libveinmorph,
    dependencies : deps)
  test(name, exe, suite : 'unit', timeout : 300,
    env : ['VM_SOURCE_DIR=' + meson.project_source_root()])
endforeach

# End-to-end error paths and interruption of `veinmorph run` (needs h5dump, from hdf5-tools).
test('cli_errors', find_program('bash'), args : [files('test_cli_errors.sh'), veinmorph_exe],
  suite : 'cli', timeout : 600, env : ['VM_SOURCE_DIR=' + meson.project_source_root()])

# `veinmorph design` end to end on an 11 x 4 mesh: best layout reruns to its error, SIGINT
# and --resume, bad inputs (needs /usr/bin/python3 with h5py).
test('cli_design', find_program('bash'), args : [files('test_cli_design.sh'), veinmorph_exe],
  suite : 'cli', timeout : 300)

# What `veinmorph run` and `veinmorph info` say about a shape that passes through itself
# (fork_c to t = 14; needs /usr/bin/python3 with h5py).
test('cli_selfcheck', find_program('bash'), args : [files('test_cli_selfcheck.sh'), veinmorph_exe],
  suite : 'cli', timeout : 300, env : ['VM_SOURCE_DIR=' + meson.project_source_root()])
# Stability test and saddle escape end to end: uniform_a to t = 6 with escape off (a saddle,
# flagged in the file, on stderr and by info) and on (needs /usr/bin/python3 with h5py).
test('cli_stable', find_program('bash'), args : [files('test_cli_stable.sh'), veinmorph_exe],
  suite : 'cli', timeout : 300, env : ['VM_SOURCE_DIR=' + meson.project_source_root()])
# [mechanics] contact = barrier: fork_c to t = 14 with and without it, and its bad input.
test('cli_contact', find_program('bash'), args : [files('test_cli_contact.sh'), veinmorph_exe],
  suite : 'cli', timeout : 600, env : ['VM_SOURCE_DIR=' + meson.project_source_root()])

# Results must not depend on OMP_NUM_THREADS / OPENBLAS_NUM_THREADS or on -j, and a run must
# not hang with an OpenMP BLAS (needs /usr/bin/python3 with h5py).
test('blas_threads', find_program('bash'),
  args : [files('test_blas_threads.sh'), veinmorph_exe, meson.project_source_root()],
  suite : 'cli', timeout : 900)

# valgrind memcheck of a small run (not with the sanitizers, which valgrind cannot host).
valgrind_prog = find_program('valgrind', required : false)
if valgrind_prog.found() and get_option('b_sanitize') == 'none'
  test('valgrind', find_program('bash'),
    args : [files('test_valgrind.sh'), veinmorph_exe, files('valgrind.supp')],
    suite : 'cli', timeout : 600)
endif
# The figure scripts (analysis/) on synthetic result files; skips itself (exit 77) when
# /usr/bin/python3 lacks numpy, h5py or matplotlib.
test('analysis', find_program('test_analysis.sh'),
  args : [meson.project_source_root(), veinmorph_exe.full_path()], depends : veinmorph_exe,
  suite : 'analysis', timeout : 240)

# The installed library seen from outside: headers compile alone, libveinmorph.so exports
# exactly the VM_API functions, and a program built with pkg-config alone (tests/consumer)
# agrees with `veinmorph run` (needs pkg-config, nm, objdump and h5dump).
test('install', find_program('bash'),
  args : [files('test_install.sh'), meson.project_build_root(), meson.project_source_root(),
          veinmorph_exe, get_option('pkgconfig.relocatable') ? 'true' : 'false',
          get_option('b_sanitize')],
  depends : [libveinmorph_shared, libveinmorph_static, veinmorph_exe],
  suite : 'cli', timeout : 300)

# `veinmorph sweep --resume` after SIGINT and SIGKILL against an uninterrupted sweep, bit for
# bit; refusals; progress lines (needs /usr/bin/python3 with h5py).
test('cli_sweep', find_program('bash'), args : [files('test_cli_sweep.sh'), veinmorph_exe],
  suite : 'cli', timeout : 300)

# `mpirun -n N veinmorph sweep` (N = 1, 2, 3) bit-identical to a -j 1 sweep; a failing case,
# SIGINT to mpirun and a killed worker, each resumed (skips, exit 77, without -Dmpi).
test('mpi_sweep', find_program('bash'),
  args : [files('test_mpi_sweep.sh'), veinmorph_exe, mpi_dep.found() ? 'yes' : 'no'],
  suite : 'cli', timeout : 600)

# `mpirun -n N veinmorph design` (N = 1, 2, 3): the trial log, best layout and its forward run
# as in a -j 1 search with the same seed (skips, exit 77, without -Dmpi).
test('mpi_design', find_program('bash'),
  args : [files('test_mpi_design.sh'), veinmorph_exe, mpi_dep.found() ? 'yes' : 'no'],
  suite : 'cli', timeout : 600)

# The XDMF index opened by ParaView's own readers (pvpython, headless): time steps, points,
# triangles, arrays and values against the HDF5 file, for a run, a flow-only run and a sweep.
# Skips (exit 77) only when pvpython is missing; CI installs paraview (.ci/packages).
test('paraview', find_program('bash'),
  args : [files('test_paraview.sh'), veinmorph_exe, meson.project_source_root()],
  suite : 'cli', timeout : 300)

# The documents hold together: every relative markdown link and anchor resolves, every
# "docs/model.md §N" names a section, and no file cites a document the repository does not
# hold. The self-test runs the same checks on a tree with known faults.
docs_python = find_program('/usr/bin/python3', required : false)
if docs_python.found()
  test('docs', docs_python, args : [files('check_docs.py'), meson.project_source_root()],
    suite : 'docs')
  test('docs_self_test', docs_python, args : [files('check_docs.py'), '--self-test'],
    suite : 'docs')
endif
