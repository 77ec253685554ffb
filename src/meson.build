# Library sources by layer (README, "Layout of the source"): model, io, pipeline.
model_sources = files(
  'model/status.c',
  'model/params.c',
  'model/version.c',
  'model/clock.c',
  'model/mesh.c',
  'model/flow.c',
  'model/flow_integrators.c',
  'model/flow_adjoint.c',
  'model/tau_fit.c',
  'model/design.c',
  'model/energy.c',
  'model/shape.c',
  'model/newton.c',
  'model/lbfgs.c',
  'model/curvature.c',
  'model/curvature_vjp.c',
  'model/shape_adjoint.c',
  'model/selfcheck.c',
  'model/contact.c',
)

io_sources = files(
  'io/spice.c',
  'io/h5.c',
  'io/field.c',
  'io/ini_source.c',
  'io/ini_value.c',
  'io/scene.c',
  'io/scene_keys.c',
  'io/scene_read.c',
  'io/sweep.c',
  'io/xdmf.c',
)

pipeline_sources = files(
  'pipeline/run.c',
  'pipeline/sink_h5.c',
  'pipeline/sweep.c',
  'pipeline/describe.c',
)

# The inverse design: targets, search spaces, the objective, the NLopt driver, the trial
# log, inverse-design files and the whole run (include/veinmorph/inverse*.h).
inverse_sources = files(
  'inverse/space.c',
  'inverse/target.c',
  'inverse/eval.c',
  'inverse/search.c',
  'inverse/log.c',
  'inverse/config.c',
  'inverse/forward.c',
  'inverse/metric.c',
  'inverse/library.c',
  'inverse/run.c',
)

cli_sources = files(
  'cli/main.c',
  'cli/options.c',
  'cli/cmd_info.c',
  'cli/cmd_run.c',
  'cli/cmd_sweep.c',
  'cli/cmd_export_spice.c',
  'cli/cmd_bench.c',
  'cli/cmd_bench_shape.c',
  'cli/kernel_costs.c',
  'cli/cmd_bench_flow.c',
  'cli/cmd_design.c',
  'cli/cmd_xdmf.c',
  'cli/command_line.c',
)

# The MPI drivers of sweep and design, built into the CLI only when MPI is found (meson.build, -Dmpi).
cli_mpi_sources = files('cli/mpi.c')

# Built once, as position-independent objects (b_staticpic) with hidden visibility: the
# CLI, the tests, the fuzz targets and the benchmarks link this archive (they reach internal
# functions too); the installed libraries are made from the same objects.
libveinmorph = static_library('veinmorph_internal',
  model_sources + io_sources + pipeline_sources + inverse_sources + [git_h],
  include_directories : [inc, build_inc],
  dependencies : deps,
  gnu_symbol_visibility : 'hidden',
  pic : true,
  install : false)

# What another program links: a shared library that exports only the VM_API functions
# (every other symbol stays hidden), and a static archive for static links.
libveinmorph_shared = shared_library('veinmorph',
  link_whole : libveinmorph,
  dependencies : deps,
  version : meson.project_version(),
  soversion : meson.project_version().split('.')[0],
  link_args : ['-Wl,--version-script=' + meson.current_source_dir() / 'veinmorph.map'],
  link_depends : files('veinmorph.map'),
  install : true)
libveinmorph_static = static_library('veinmorph',
  objects : libveinmorph.extract_all_objects(recursive : true),
  dependencies : deps,
  install : true)

# The shared option conventions (getopt_long, --version), linked by the bench programs too.
cli_options_source = files('cli/options.c')
# The shape benchmark's body, shared by `veinmorph bench shape` and bench/bench_shape.c.
cmd_bench_shape_source = files('cli/cmd_bench_shape.c', 'cli/kernel_costs.c')
# The energy kernels' unit costs, shared by `veinmorph bench shape --only kernels` and
# bench/bench_kernels.c.
kernel_costs_source = files('cli/kernel_costs.c')
# The flow benchmark's body, shared by `veinmorph bench flow` and bench/bench_flow.c.
cmd_bench_flow_source = files('cli/cmd_bench_flow.c')
