# Benchmarks print figures; they never fail on a slow machine. Run: meson test -C build --benchmark
bench_shape_exe = executable('bench_shape',
  'bench_shape.c', cmd_bench_shape_source, cli_options_source, git_h,
  include_directories : [inc, build_inc],
  link_with : libveinmorph,
  dependencies : deps)
benchmark('shape', bench_shape_exe, timeout : 1800)
bench_flow_exe = executable('bench_flow',
  'bench_flow.c', cmd_bench_flow_source, cli_options_source, git_h,
  include_directories : [inc, build_inc],
  link_with : libveinmorph,
  dependencies : deps)
benchmark('flow', bench_flow_exe, timeout : 1800)
bench_inverse_exe = executable('bench_inverse', 'bench_inverse.c',
  include_directories : [inc, build_inc],
  link_with : libveinmorph,
  dependencies : deps)
benchmark('inverse', bench_inverse_exe, timeout : 3600)
# The self-intersection check against the shape solve it follows (fork_c, default mesh).
bench_selfcheck_exe = executable('bench_selfcheck', 'bench_selfcheck.c',
  include_directories : [inc, build_inc],
  link_with : libveinmorph,
  dependencies : deps)
benchmark('selfcheck', bench_selfcheck_exe, timeout : 1800)
bench_gradient_exe = executable('bench_gradient', 'bench_gradient.c',
  include_directories : [inc, build_inc],
  link_with : libveinmorph,
  dependencies : deps)
benchmark('gradient', bench_gradient_exe, args : ['--timing'], timeout : 1800)
# LD_PRELOAD counter of CHOLMOD factorisations and solves (count_cholmod.c says how to use it).
shared_module('count_cholmod', 'count_cholmod.c',
  dependencies : cc.find_library('dl', required : false))
# Unit costs of the energy kernels at a result file's shape, linked against the shared
# library so that two builds are compared side by side through LD_LIBRARY_PATH (see its
# header). Not a meson benchmark: it needs a result file.
executable('bench_kernels', 'bench_kernels.c', kernel_costs_source,
  include_directories : [inc, build_inc],
  link_with : libveinmorph_shared,
  dependencies : deps)
