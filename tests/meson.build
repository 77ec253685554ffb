# One test program per module; each links the library and may reach internal functions.
test_programs = {
  'mesh' : 'test_mesh.c',
  'design' : 'test_design.c',
  'inverse' : 'test_inverse.c',
  'scene' : 'test_scene.c',
  'energy' : 'test_energy.c',
  'shape' : 'test_shape.c',
  'curvature' : 'test_curvature.c',
}

# The inverse design against the real forward model, once flow and shape are in the build.
if have_forward
  test_programs += {'inverse_forward' : 'test_inverse_forward.c'}
endif

foreach name, src : test_programs
  exe = executable('test_' + name, src,
    include_directories : [inc, build_inc],
    link_with : libveinmorph,
    dependencies : deps)
  test(name, exe, suite : 'unit', timeout : 300,
    env : ['VM_SOURCE_DIR=' + meson.project_source_root()])
endforeach

# The inverse design's benchmark (figures, not pass/fail): meson test --benchmark -C build
if have_forward
  bench_inverse = executable('bench_inverse', '../bench/bench_inverse.c',
    include_directories : [inc, build_inc],
    link_with : libveinmorph,
    dependencies : deps)
  benchmark('inverse', bench_inverse, timeout : 3600)
endif
