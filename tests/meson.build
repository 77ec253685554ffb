# One test program per module; each links the library and may reach internal functions.
test_programs = {
  'mesh' : 'test_mesh.c',
  'flow' : 'test_flow.c',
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
  'field' : 'test_field.c',
  'extremes' : 'test_extremes.c',
  'inverse_forward' : 'test_inverse_forward.c',
  'xdmf' : 'test_xdmf.c',
  'selfcheck' : 'test_selfcheck.c',
  'contact' : 'test_contact.c',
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
