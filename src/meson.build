# Library sources by layer (see ARCHITECTURE in the README): model, io, pipeline.
model_sources = files(
  'model/status.c',
  'model/mesh.c',
  'model/design.c',
)

io_sources = files(
  'io/h5.c',
  'io/field.c',
  'io/ini_source.c',
  'io/scene.c',
  'io/sweep.c',
  'io/xdmf.c',
)

pipeline_sources = files(
)

cli_sources = files(
  'cli/main.c',
  'cli/cmd_info.c',
  'cli/cmd_xdmf.c',
)

libveinmorph = static_library('veinmorph',
  model_sources + io_sources + pipeline_sources,
  include_directories : [inc, build_inc],
  dependencies : deps,
  gnu_symbol_visibility : 'hidden',
  install : true)
