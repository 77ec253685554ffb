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

# The BLAS under CHOLMOD's supernodal factorisation (73 % of a run's time with the reference
# BLAS). Debian's OpenBLAS openmp build is linked by its full path, ahead of libcholmod's own
# libblas.so.3 in the search order, so CHOLMOD's dgemm_/dsyrk_/dtrsm_/dpotrf_ bind to it
# whatever the libblas.so.3 alternative says; its directory need not be on the loader's path,
# hence the rpath. The library keeps it to one thread per call (src/model/serial.h), so results do
# not depend on OMP_NUM_THREADS or OPENBLAS_NUM_THREADS. Only the runtime package
# (libopenblas0-openmp) is needed. 'system' keeps whatever libblas.so.3 points to.
fs = import('fs')
blas_dep = declare_dependency()
blas_name = 'system libblas.so.3'
if get_option('blas') != 'system'
  multiarch = run_command(cc.cmd_array() + ['-print-multiarch'], check : false).stdout().strip()
  openblas_dir = '/usr/lib' / multiarch / 'openblas-openmp'
  openblas_so = openblas_dir / 'libopenblas.so.0'
  gslcblas_so = run_command(cc.cmd_array() + ['-print-file-name=libgslcblas.so.0'],
                            check : false).stdout().strip()
  if multiarch != '' and fs.is_file(openblas_so) and fs.is_file(gslcblas_so)
    # GSL's cblas_* calls stay on GSL's own CBLAS (libgslcblas, named first), as before:
    # OpenBLAS exports cblas_* too, and would otherwise take them over, outside the serial
    # wrapper (seen: gsl_eigen_symmv's rotations threaded on the main thread only, a -j 1
    # sweep's max_extent 1 ulp away from -j 2's).
    blas_dep = declare_dependency(link_args : ['-Wl,--push-state,--no-as-needed', gslcblas_so,
                                               openblas_so, '-Wl,--pop-state',
                                               '-Wl,-rpath,' + openblas_dir])
    blas_name = 'OpenBLAS (openmp build, one thread per call): ' + openblas_so
  elif get_option('blas') == 'openblas-openmp'
    error('-Dblas=openblas-openmp: ' + openblas_so +
          ' not found (apt-get install libopenblas0-openmp)')
  endif
endif
message('BLAS under CHOLMOD: ' + blas_name)

deps = [m_dep, gsl_dep, hdf5_dep, inih_dep, nlopt_dep, omp_dep, cholmod_dep, blas_dep]

inc = include_directories('include', 'src')

conf = configuration_data()
conf.set_quoted('VM_VERSION_STRING', meson.project_version())
conf.set_quoted('VM_BLAS_LINKED', blas_name)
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

# MPI is the CLI's alone (src/cli/mpi.c): the library stays free of it.
mpi_dep = dependency('mpi', language : 'c', required : get_option('mpi'))
cli_mpi_args = []
if mpi_dep.found()
  cli_sources += cli_mpi_sources
  cli_mpi_args = ['-DVM_HAVE_MPI=1']
endif
message('MPI sweeps: ' + (mpi_dep.found() ? 'yes' : 'no'))

veinmorph_exe = executable('veinmorph', cli_sources, git_h,
  include_directories : [inc, build_inc],
  link_with : libveinmorph,
  dependencies : deps + [mpi_dep],
  c_args : cli_mpi_args,
  install : true)

subdir('tests')
subdir('fuzz')
subdir('bench')
