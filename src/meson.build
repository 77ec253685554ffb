# Library sources by layer (see ARCHITECTURE in the README): model, io, pipeline.
model_sources = files(
  'model/status.c',
  'model/clock.c',
  'model/mesh.c',
  'model/flow.c',
  'model/flow_integrators.c',
  'model/tau_fit.c',
  'model/design.c',
  'model/energy.c',
  'model/shape.c',
  'model/newton.c',
  'model/lbfgs.c',
  'model/curvature.c',
  'model/selfcheck.c',
  'model/contact.c',
)

io_sources = files(
  'io/spice.c',
  'io/h5.c',
  'io/field.c',
  'io/ini_source.c',
  'io/scene.c',
  'io/sweep.c',
  'io/xdmf.c',
)

pipeline_sources = files(
  'pipeline/run.c',
  'pipeline/sweep.c',
  'pipeline/inverse_space.c',
  'pipeline/inverse_target.c',
  'pipeline/inverse_eval.c',
  'pipeline/inverse_search.c',
  'pipeline/inverse_log.c',
  'pipeline/inverse_config.c',
  'pipeline/inverse_forward.c',
  'pipeline/inverse_run.c',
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
  'cli/cmd_bench_flow.c',
  'cli/cmd_design.c',
  'cli/cmd_xdmf.c',
)

libveinmorph = static_library('veinmorph',
  model_sources + io_sources + pipeline_sources,
  include_directories : [inc, build_inc],
  dependencies : deps,
  gnu_symbol_visibility : 'hidden',
  install : true)

# The shape benchmark's body, shared by `veinmorph bench shape` and bench/bench_shape.c.
cmd_bench_shape_source = files('cli/cmd_bench_shape.c')
# The flow benchmark's body, shared by `veinmorph bench flow` and bench/bench_flow.c.
cmd_bench_flow_source = files('cli/cmd_bench_flow.c')
