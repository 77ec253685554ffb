# The public headers, installed as <veinmorph/NAME.h>; version.h is generated from the
# project version.
public_headers = files(
  'analysis.h',
  'contact.h',
  'design.h',
  'flow.h',
  'inverse.h',
  'inverse_forward.h',
  'inverse_library.h',
  'inverse_run.h',
  'inverse_search.h',
  'inverse_space.h',
  'inverse_target.h',
  'mesh.h',
  'run.h',
  'scene.h',
  'selfcheck.h',
  'shape.h',
  'spice.h',
  'status.h',
  'sweep.h',
  'xdmf.h',
)
install_headers(public_headers, subdir : 'veinmorph')

version_parts = meson.project_version().split('.')
version_conf = configuration_data()
version_conf.set('VM_VERSION_MAJOR', version_parts[0])
version_conf.set('VM_VERSION_MINOR', version_parts[1])
version_conf.set('VM_VERSION_PATCH', version_parts[2])
version_conf.set('VM_VERSION_STRING', meson.project_version())
version_h = configure_file(input : 'version.h.in', output : 'version.h',
  configuration : version_conf,
  install : true, install_dir : get_option('includedir') / 'veinmorph')
