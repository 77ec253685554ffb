project('veinmorph', 'c',
  version : '0.1.0',
  license : 'MIT',
  meson_version : '>= 0.63',
  default_options : ['c_std=c11', 'warning_level=3', 'buildtype=release', 'b_ndebug=if-release',
                     'pkgconfig.relocatable=true'])

cc = meson.get_compiler('c')

add_project_arguments('-D_POSIX_C_SOURCE=200809L', '-DVM_BUILDING_LIB', language : 'c')

# Dependencies, each named in the README with its Debian package.
m_dep = cc.find_library('m', required : true)
gsl_dep = dependency('gsl')
hdf5_dep = dependency('hdf5', language : 'c')
inih_dep = dependency('inih')
nlopt_dep = dependency('nlopt')
omp_dep = dependency('openmp')
# Debian 12's SuiteSparse 5 ships no pkg-config file for CHOLMOD; fall back to the library.
cholmod_dep = dependency('cholmod', required : false)
if not cholmod_dep.found()
  cholmod_lib = cc.find_library('cholmod', required : true)
  cholmod_inc = include_directories('/usr/include/suitesparse')
  if not cc.has_header('cholmod.h', include_directories : cholmod_inc)
    error('cholmod.h not found: install libsuitesparse-dev')
  endif
  cholmod_dep = declare_dependency(dependencies : cholmod_lib, include_directories : cholmod_inc)
endif

deps = [m_dep, gsl_dep, hdf5_dep, inih_dep, nlopt_dep, omp_dep, cholmod_dep]

inc = include_directories('include', 'src')

conf = configuration_data()
conf.set_quoted('VM_VERSION_STRING', meson.project_version())
configure_file(output : 'vm_config.h', configuration : conf)
build_inc = include_directories('.')

# The git commit of the source tree, refreshed at every build (vm_git.h, VM_GIT_COMMIT): the
# result files' provenance and the CLI's --version. "unknown" when git or the .git folder is
# missing.
git_h = vcs_tag(
  command : ['git', '-C', meson.project_source_root(), 'describe', '--always', '--dirty',
             '--abbrev=40', '--match=no-tag-matches-this'],
  input : 'src/vm_git.h.in', output : 'vm_git.h', fallback : 'unknown')

subdir('include/veinmorph')

# libFuzzer builds (fuzz/run.sh) instrument the library for coverage too.
if get_option('fuzz')
  add_project_arguments('-fsanitize=fuzzer-no-link', language : 'c')
endif

subdir('src')

# For another meson project that takes veinmorph as a subproject:
#   dependency('veinmorph') (with the wrap's [provide]) or subproject('veinmorph')
#   .get_variable('veinmorph_dep'). Links the shared library, public headers only.
veinmorph_dep = declare_dependency(link_with : libveinmorph_shared,
  include_directories : include_directories('include'),
  sources : version_h,
  version : meson.project_version())
meson.override_dependency('veinmorph', veinmorph_dep)

# veinmorph.pc for programs built outside meson: cc $(pkg-config --cflags --libs veinmorph).
# The dependencies are private (Requires.private / Libs.private): the public headers
# include none of theirs, and only a static link needs them.
pkg = import('pkgconfig')
pkg.generate(libveinmorph_shared,
  name : 'veinmorph',
  description : 'Thin sheet fed by a vein network: flow, least-energy shape, curvature',
  libraries_private : deps)

veinmorph_exe = executable('veinmorph', cli_sources, git_h,
  include_directories : [inc, build_inc],
  link_with : libveinmorph,
  dependencies : deps,
  install : true)

subdir('tests')
subdir('fuzz')
subdir('bench')
