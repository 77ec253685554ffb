# Library sources by layer (see ARCHITECTURE in the README): model, io, pipeline.
model_sources = files(
  'model/status.c',
  'model/mesh.c',
  'model/design.c',
  'model/energy.c',
  'model/shape.c',
  'model/newton.c',
  'model/lbfgs.c',
  'model/curvature.c',
)

io_sources = files(
  'io/h5.c',
  'io/field.c',
  'io/ini_source.c',
  'io/scene.c',
  'io/sweep.c',
)

pipeline_sources = files(
  'pipeline/inverse_space.c',
  'pipeline/inverse_target.c',
  'pipeline/inverse_eval.c',
  'pipeline/inverse_search.c',
  'pipeline/inverse_log.c',
  'pipeline/inverse_config.c',
)

cli_sources = files(
  'cli/main.c',
  'cli/cmd_info.c',
  'cli/cmd_bench_shape.c',
)

# The inverse design's real forward evaluation, its whole run and 'veinmorph design' need the
# flow and shape solvers and the run pipeline (src/pipeline/run.c); until those are in the
# build only the search machinery is (it runs on the mock forward model).
fs = import('fs')
have_forward = (fs.exists('model/flow.c') and fs.exists('model/shape.c') and
                fs.exists('model/curvature.c'))
if have_forward
  pipeline_sources += files(
    'pipeline/inverse_forward.c',
    'pipeline/inverse_run.c',
  )
  cli_sources += files(
    'cli/cmd_design.c',
  )
  add_project_arguments('-DVM_HAVE_DESIGN', language : 'c')
endif

libveinmorph = static_library('veinmorph',
  model_sources + io_sources + pipeline_sources,
  include_directories : [inc, build_inc],
  dependencies : deps,
  gnu_symbol_visibility : 'hidden',
  install : true)

# The shape benchmark's body, shared by `veinmorph bench shape` and bench/bench_shape.c.
cmd_bench_shape_source = files('cli/cmd_bench_shape.c')
